"""Scripted experts for every task: ``make_expert(env)``."""

from __future__ import annotations

import importlib

from envs.experts.base import ScriptedExpert

# Task env class name -> "module:ExpertClass" (imported on first use).
_EXPERTS = {
    "LiftBottleEnv": "envs.experts.lift_bottle:LiftBottleExpert",
    "PullOutKeyEnv": "envs.experts.pull_out_key:PullOutKeyExpert",
    "InsertHoleEnv": "envs.experts.insert_hole:InsertHoleExpert",
    "InsertHDMIEnv": "envs.experts.insert_hdmi:InsertHDMIExpert",
}


def make_expert(env, noise: float = 0.1, seed: int | None = None, touch: bool = True) -> ScriptedExpert:
    """The scripted expert of ``env``'s task (``env`` may be wrapped).

    Args:
        env: an env made by ``gymnasium.make("vtrl/...")`` or a task class.
        noise: standard deviation of the Gaussian noise on the motion dimensions of the action.
        seed: seed of the noise generator.
        touch: ``False`` for the touch-blind variant, which acts on its prior where the full
            expert acts on what it feels (see ``envs.experts.base``).
    """
    name = type(env.unwrapped).__name__
    if name not in _EXPERTS:
        raise ValueError(f"no scripted expert for {name}; experts exist for {sorted(_EXPERTS)}")
    module, cls = _EXPERTS[name].split(":")
    return getattr(importlib.import_module(module), cls)(env, noise=noise, seed=seed, touch=touch)


__all__ = ["ScriptedExpert", "make_expert"]
