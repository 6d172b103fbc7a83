"""Expert episodes of every task: videos and a summary (a look at the tasks; the main job is recipes/pipeline.py).

    python -m recipes.demo --episodes 3 --out runs/demo

Writes ``<out>/<Task>.mp4`` (camera image beside the left and right tactile images) and
``<out>/summary.json`` (per-episode seed, success, length and return; success rate per task).
``--grids`` also writes ``<out>/<Task>_touch.png``: camera, tactile images, indentation and shear at
the key moments of the first episode (``vtrl.touch_figure``; the README's pictures).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import envs
from encoders.atomic import write_atomic
from vtrl.touch_figure import key_moments, touch_grid
from vtrl.training.cli import ExpertArgs, parse_args
from vtrl.video import write_video


@dataclass
class Args(ExpertArgs):
    """Which expert episodes to record."""

    episodes: int = 3
    """Expert episodes per task."""
    out: Path = Path("runs/demo")
    """Output folder."""
    grids: bool = False
    """Also draw the key moments of touch (a PNG per task)."""


def main(args: Args) -> Path:
    args.out.mkdir(parents=True, exist_ok=True)
    summary = {"config": {**asdict(args), "out": str(args.out)}, "tasks": {}}
    for task in args.tasks:
        env_id = envs.TASKS[task].env_id
        env = envs.make_env(task)
        start = time.perf_counter()
        episodes = [envs.run_expert(env, args.seed + i, args.noise, keep=True) for i in range(args.episodes)]
        elapsed = time.perf_counter() - start
        frames = [envs.compose_frame(obs) for ep in episodes for obs in ep.observations]
        video = write_video(args.out / f"{task}.mp4", frames, fps=env.unwrapped.config.control_hz)
        env.close()
        if args.grids:
            observations = episodes[0].observations
            outcome = "success" if episodes[0].success else "failure"
            touch_grid(observations, key_moments(observations), args.out / f"{task}_touch.png",
                       title=f"{env_id}, expert, seed {args.seed} ({outcome})")
        steps = sum(ep.length for ep in episodes)
        summary["tasks"][task] = {
            "env_id": env_id,
            "success_rate": sum(ep.success for ep in episodes) / len(episodes),
            "episodes": [ep.record() for ep in episodes],
            "video": video.name,
            "steps_per_second": steps / elapsed,
        }
        print(f"{task:<11} success {summary['tasks'][task]['success_rate']:.0%} over {len(episodes)} episodes -> {video}")
    path = write_atomic(args.out / "summary.json", json.dumps(summary, indent=2))
    print(f"summary: {path}")
    return path


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
