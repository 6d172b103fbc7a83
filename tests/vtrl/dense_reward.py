"""Policies saved to evaluate on the dense reward, for tests that compare evaluation records.

A record holds seed, success, return (``ret``), length and sim_unstable. On the sparse reward an untrained policy fails every
episode, so its records are ``(seed, False, 0.0, horizon)`` whatever it does, and two such records are
equal whatever the actions were. On the dense reward the return sums a shaping term over every step: it
moves when any action moves (a 1e-3 weight change shows at the sixth digit), so equal records mean equal
trajectories."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from vtrl.run_info import RunInfo


def dense(run: RunInfo) -> RunInfo:
    """``run`` with its env on the dense reward."""
    return dataclasses.replace(run, env={**run.env, "reward_type": "dense"})


def save_dense(policy, folder: str | Path, run: RunInfo, **kwargs) -> Path:
    """``policy`` saved at ``folder`` with ``dense(run)`` as its run.json (``kwargs`` go to save_pretrained)."""
    return policy.save_pretrained(folder, beside=[dense(run).write], **kwargs)


def returns_vary(result: dict) -> bool:
    """Whether the episodes' returns are all nonzero and all different: the records carry the trajectories."""
    returns = [e["ret"] for e in result["episodes"]]
    return 0.0 not in returns and len(set(returns)) == len(returns)
