"""Expert episodes of every task: videos and a summary (a look at the tasks; the main job is recipes/pipeline.py).

    python -m recipes.demo --episodes 3 --out runs/demo

Writes ``<out>/<Task>.mp4`` (camera image beside the left and right tactile images) and
``<out>/summary.json`` (per-episode seed, success, length and return; success rate per task).
``--grids`` also writes ``<out>/<Task>_touch.png``: camera, tactile images, indentation and shear at
the key moments of the first episode (``vtrl.touch_figure``; the README's pictures).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import envs
from vtrl.touch_figure import key_moments, touch_grid
from vtrl.video import write_video


def main(argv=None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=list(envs.TASKS), choices=list(envs.TASKS))
    parser.add_argument("--episodes", type=int, default=3, help="expert episodes per task")
    parser.add_argument("--seed", type=int, default=0, help="first seed; episode i uses seed + i")
    parser.add_argument("--noise", type=float, default=0.1, help="expert action noise")
    parser.add_argument("--out", type=Path, default=Path("runs/demo"))
    parser.add_argument("--grids", action="store_true", help="also draw the key moments of touch (PNG per task)")
    args = parser.parse_args(argv)

    args.out.mkdir(parents=True, exist_ok=True)
    summary = {"config": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}, "tasks": {}}
    for task in args.tasks:
        env_id = envs.TASKS[task][0]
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
    path = args.out / "summary.json"
    path.write_text(json.dumps(summary, indent=2))
    print(f"summary: {path}")
    return path


if __name__ == "__main__":
    main()
