"""Environment steps per second on one core, against the floor of the raw MuJoCo calls.

For each task, one scripted-expert episode (seed 0) is recorded and replayed in three modes:
physics only, plus tactile (indentation maps, shear fields, shaded images with markers), plus the
RGB camera (the default, full observation). Each mode's floor replays the same trajectory calling
only what MuJoCo must do for it, timed the same way: ``n_substeps`` x ``mj_step`` +
``mj_kinematics`` + ``mj_collision``, plus ``mj_multiRay`` over the pad's ray grid for each pad in
contact (tactile; 23 x 18 rays at the default 0.8 mm pitch), plus ``update_scene`` + ``render``
(RGB). Everything else in a step (action handling, force capture, the material model, shear,
shading, markers, observation assembly) is our overhead, so ``ratio = step time / floor``.

The env and its floor replay in lockstep (one env step, then the same step of the floor, on two
copies of the env), and each cell sums, over the steps, each step's best time over ``--repeats``
replays: on a machine shared with other jobs both sides see the same load, and a step that was
slowed down in one replay counts with its time of another.

``--clock cpu`` times with the process's CPU time instead of the wall clock: on a machine shared
with other jobs, preemption then does not count (cache contention still does).

    python benchmarks/env_step.py [--tasks ...] [--repeats 3] [--clock wall|cpu]
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Literal

os.environ.setdefault("OMP_NUM_THREADS", "1")

import envs  # noqa: E402  (before mujoco: it picks the GL backend when imported)
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from vtrl.training.cli import parse_args  # noqa: E402

_clock = time.perf_counter
MODES = {"physics": dict(rgb=False, tactile=False), "+tactile": dict(rgb=False, tactile=True), "+rgb (full)": dict()}


def record_actions(task: str, seed: int) -> list[np.ndarray]:
    """The actions of the task's expert episode from ``reset(seed=seed)``."""
    return envs.run_expert(envs.make_env(task), seed, keep=True).actions


def floor_step(env, a) -> float:
    """One control step of ``env`` with only the MuJoCo calls of its mode (the floor), timed."""
    m, d = env.model, env.data
    env._apply_action(env._check_action(a))  # our code: not part of the floor
    start = _clock()
    for _ in range(env.n_substeps):
        mujoco.mj_step(m, d)
    mujoco.mj_kinematics(m, d)
    mujoco.mj_collision(m, d)
    total = _clock() - start
    if env.config.tactile:
        gel = env._gel
        for p, pad in enumerate(gel.pads):
            pairs = d.contact.geom[: d.ncon]
            if not (pairs == pad.geom_id).any():
                continue
            rot = d.geom_xmat[pad.geom_id].reshape(3, 3)
            origin = d.geom_xpos[pad.geom_id] + rot @ pad._origin_local
            vec = (pad._dirs_local @ rot.T).reshape(-1)
            geomid, dist = gel._geomid[p], gel._dist[p]
            start = _clock()
            mujoco.mj_multiRay(m, d, origin, vec, envs.tactile.RAY_GROUPS, True, pad.body_id,
                               geomid, dist, None, dist.size, pad._cutoff)
            total += _clock() - start
    if env.config.rgb:
        if env._renderer is None:
            env._get_obs()  # creates the renderer (untimed, once)
        start = _clock()
        env._renderer.update_scene(d, env._camera)
        env._renderer.render()
        total += _clock() - start
    return total


def time_mode(task: str, mode: dict, actions, seed: int, repeats: int) -> tuple[float, float]:
    """(env, floor) seconds per step: the env and its floor replayed in lockstep, each step's best
    time over ``repeats`` replays, averaged over the steps."""
    env = envs.make_env(task, **mode).unwrapped
    floor = envs.make_env(task, **mode).unwrapped
    best = np.full((2, len(actions)), np.inf)
    for _ in range(repeats):
        env.reset(seed=seed)
        floor.reset(seed=seed)
        for i, a in enumerate(actions):
            start = _clock()
            env.step(a)
            t_env = _clock() - start
            best[:, i] = np.minimum(best[:, i], (t_env, floor_step(floor, a)))
    env.close()
    floor.close()
    t_env, t_floor = best.mean(axis=1)
    return float(t_env), float(t_floor)


@dataclass
class Args:
    """Which tasks to time, and how."""

    tasks: list[Literal[tuple(envs.TASKS)]] = field(default_factory=lambda: list(envs.TASKS))
    """The tasks measured."""
    repeats: int = 3
    """Replays per measurement; each step's best is kept."""
    seed: int = 0
    """Reset seed of the recorded expert episode."""
    clock: Literal["wall", "cpu"] = "wall"
    """Wall clock or process CPU time."""


def main(args: Args):
    global _clock
    _clock = time.perf_counter if args.clock == "wall" else time.process_time
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core

    print("| task | mode | floor steps/s | env steps/s | step / floor |")
    print("|---|---|---|---|---|")
    for task in args.tasks:
        actions = record_actions(task, args.seed)
        for name, mode in MODES.items():
            e, f = time_mode(task, mode, actions, args.seed, args.repeats)
            print(f"| {task} | {name} | {1 / f:,.0f} | {1 / e:,.0f} | {e / f:.2f}x |", flush=True)


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
