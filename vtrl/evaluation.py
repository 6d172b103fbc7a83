"""Evaluating a policy on a fixed list of initial conditions, on both cores.

A policy is a checkpoint folder (``encoders.checkpoint``; or the run folder that holds it): its ``kind``
is one of ``POLICY_KINDS`` (BC's ACT, the RL-tuned residual, the SB3 baseline) and its ``run.json``
(``vtrl.run_info.RunInfo``) gives its task, encoder and env sizes. Loaded, it follows
one protocol: ``observation_keys``, ``env_transforms()`` (transforms appended after the VT-MUSE transform,
e.g. the residual's base policy), ``reset()`` at every episode start and ``select_action(obs)``.

Every method is evaluated on the same seeds (``initial_conditions``), so that results pair up
episode by episode. An episode is the one episode loop, ``envs.run_episode``, on the task's env
(``envs.make_env``) from ``reset(seed=s)``, with the policy as its ``act`` (``PolicyActor``: the
observations pass the policy's env transforms, for ``act-vt-muse`` the ``VTMuseTransform`` of its
encoder, exactly as in a TorchRL ``TransformedEnv``). The policy acts in ``eval()`` mode and
deterministically (ACT's z = 0). A result file holds the seeds and each episode's record
(``envs.Episode.record``: success, return, length); every summary is computed from those records.
"""

from __future__ import annotations

import functools
import importlib
import json
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import Compose

import envs
from encoders.atomic import write_atomic
from encoders.checkpoint import CONFIG_FILE, find_checkpoint
from vtrl.policies import Execution
from vtrl.run_info import RunInfo
from vtrl.training.device import autocast, set_tf32
from vtrl.transforms import VTMuseTransform
from vtrl.video import write_video
from vtrl.worker_process import worker_pool

#: Evaluation seeds start here, far from the collection seeds (0, 1, 2, ...).
EVAL_SEED_BASE = 100_000


def initial_conditions(n: int, base: int = EVAL_SEED_BASE) -> list[int]:
    """The fixed list of reset seeds of an evaluation with ``n`` episodes (the paper: 100 per task)."""
    return list(range(base, base + n))


#: Policy checkpoint kinds -> "module:class" with ``from_pretrained(folder)`` (imported when first needed).
POLICY_KINDS = {
    "act": "vtrl.policies.act_policy:ACTPolicy",
    "residual": "vtrl.rl.residual:ResidualPolicy",
    "sb3-ppo": "vtrl.rl.sb3_policy:SB3Policy",
}


def load_policy(folder: str | Path, execution: Execution | None = None):
    """The deployable policy saved in ``folder`` (or in the run folder ``folder``), in ``eval()`` mode, whatever
    its kind; with ``execution``, executing its action chunks that way (``with_execution``: act, residual)."""
    folder = find_checkpoint(folder, POLICY_KINDS)
    kind = json.loads((folder / CONFIG_FILE).read_text()).get("kind")
    if kind not in POLICY_KINDS:
        raise ValueError(f"{folder}: expected a policy of kind {' or '.join(POLICY_KINDS)}, found {kind!r}: pass the "
                         f"policy of a bc, rl or sb3 run")
    module, name = POLICY_KINDS[kind].split(":")
    policy = getattr(importlib.import_module(module), name).from_pretrained(folder).eval()
    if execution is not None and execution.overrides():
        if not hasattr(policy, "with_execution"):
            raise ValueError(f"{folder}: a {kind!r} policy acts one action per step, without action chunks, so "
                             f"n_action_steps and temporal ensembling do not apply to it (act and residual policies "
                             f"only): leave them out for this policy")
        policy.with_execution(execution)
    return policy


class PolicyActor:
    """A loaded policy as the episode loop's ``act(obs) -> action``, for ``task``.

    Each observation (a dict of arrays) becomes a TensorDict and passes the policy's env transforms: the
    ``VTMuseTransform`` of the encoder checkpoint ``encoder`` if given, then ``policy.env_transforms()``.
    They are called as a ``TransformedEnv`` calls them (``_reset`` at an episode's first observation,
    ``_call`` at every later one), so the policy reads what it would read in the TorchRL env it trained in.
    ``reset()`` starts an episode (pass it as ``run_episode``'s ``reset``). The policy and the transforms run on
    ``device``, under ``amp`` (``vtrl.training.device.autocast``); the actions come back as float32 NumPy arrays.
    """

    def __init__(self, policy, task: str | envs.Task, encoder: str | None = None, device: str | torch.device = "cpu",
                 amp: str = "none"):
        self.policy, self.device, self.amp = policy.to(device), torch.device(device), amp
        chain = ([VTMuseTransform.from_checkpoint(encoder, envs.resolve_task(task).name, device=device)]
                 if encoder is not None else [])
        self.transforms = Compose(*chain, *policy.env_transforms()).to(device)
        self.first = True

    def reset(self) -> None:
        self.policy.reset()
        self.first = True

    def observe(self, obs: dict) -> TensorDictBase:
        """``obs`` with what the env transforms write (``vt_feature``, ``base_action``), as tensors."""
        td = TensorDict({k: torch.as_tensor(v) for k, v in obs.items()}, batch_size=[], device=self.device)
        td = self.transforms._reset(td.empty(), td) if self.first else self.transforms._call(td)
        self.first = False
        return td

    def __call__(self, obs: dict) -> np.ndarray:
        with autocast(self.device, self.amp):  # the env transforms' networks and the policy's
            td = self.observe(obs)
            action = self.policy.select_action({k: td[k] for k in self.policy.observation_keys})
        return action.to(torch.float32).cpu().numpy()


def _evaluate_seeds(policy_dir: str, task: envs.Task, seeds: list[int], video_seeds: list[int], video_dir: str | None,
                    threads: int | None, device: str, amp: str, tf32: bool, execution: Execution | None) -> list[dict]:
    """Worker: load the policy (on ``device``, under ``amp``, TF32 if ``tf32``, executing as ``execution`` says) and
    its env once, run the seeds on ``threads`` torch threads."""
    if threads:
        torch.set_num_threads(threads)
    set_tf32(tf32)  # process-wide flags: a spawned worker starts with torch's defaults
    run = RunInfo.read(policy_dir)
    actor = PolicyActor(load_policy(policy_dir, execution), task, run.encoder, device, amp)
    env = envs.make_env(task, **(run.env or {}))
    records = []
    for seed in seeds:
        episode = envs.run_episode(env, actor, seed, reset=actor.reset, keep=seed in video_seeds)
        if episode.observations:
            write_video(Path(video_dir) / f"{task.name}_{seed}.mp4", [envs.compose_frame(o) for o in episode.observations],
                        fps=envs.EnvConfig().control_hz)
        records.append(episode.record())
    env.close()
    return records


def evaluate(policy_dir: str | Path, task: str | None = None, episodes: int = 100, workers: int = 2,
             videos: int = 0, video_dir: str | Path | None = None, seed_base: int = EVAL_SEED_BASE, *,
             threads: int | None = 1, device: str = "cpu", amp: str = "none", tf32: bool = False,
             execution: Execution | None = None) -> dict:
    """Evaluate the policy checkpoint ``policy_dir`` (BC, RL-tuned, SB3; or the run folder that holds it) on
    ``episodes`` fixed initial conditions (100: the paper's per task), in ``workers`` processes (1: this one; 2 by
    default, both cores), each running torch on ``threads`` threads (None: torch's default; 1, the default, shares the
    cores) and the policy on ``device`` under ``amp`` ("none" or "bf16": ``vtrl.training.device.autocast``), with
    CUDA's TF32 if ``tf32`` (off by default), executing
    its action chunks as ``execution`` says (None: as saved; the checkpoint is only read).

    Returns the result record: ``task``, ``method`` (``RunInfo.method``), ``checkpoint``, ``execution`` (how the
    policy executed its chunks, ``with_execution``'s fields; None for a policy without chunks), ``execution_override``
    (the fields ``execution`` set; None: as saved), ``seeds``, ``episodes`` (per-episode ``envs.Episode.record()``:
    seed, success, return, length) and ``videos`` (files of the first ``videos`` seeds).
    """
    policy_dir = find_checkpoint(policy_dir, POLICY_KINDS)
    policy = load_policy(policy_dir, execution)  # here too: a refused execution fails before the workers start
    executed = policy.execution() if hasattr(policy, "execution") else None
    run = RunInfo.read(policy_dir)
    spec = envs.resolve_task(task or run.task)  # the Task goes to the workers: they know no register_task of ours
    task = spec.name
    seeds = initial_conditions(episodes, seed_base)
    video_seeds = seeds[:videos]
    if videos and video_dir is None:
        raise ValueError("videos > 0 needs a video_dir")
    chunks = [seeds[i::workers] for i in range(workers) if seeds[i::workers]]
    job = functools.partial(_evaluate_seeds, str(policy_dir), spec, video_seeds=video_seeds,
                            video_dir=str(video_dir) if video_dir else None, threads=threads, device=device,
                            amp=amp, tf32=tf32, execution=execution)
    if workers == 1:
        parts = [job(chunks[0])]
    else:
        with worker_pool(len(chunks)) as pool:
            parts = list(pool.map(job, chunks))
    by_seed = {r["seed"]: r for part in parts for r in part}
    return {
        "task": task,
        "method": run.method,
        "checkpoint": str(Path(policy_dir).resolve()),
        "execution": executed,
        "execution_override": execution.overrides() if execution else None,
        "seeds": seeds,
        "episodes": [by_seed[s] for s in seeds],
        "videos": [f"{task}_{s}.mp4" for s in video_seeds],
    }


def write_result(result: dict, path: str | Path) -> Path:
    """Write a result record as JSON, atomically."""
    return write_atomic(path, json.dumps(result, indent=1))
