"""Train the reference baseline: Stable-Baselines3 PPO from scratch on a task, on the residual's observation.

    python -m recipes.sb3_baseline --task LiftBottle --encoder runs/enc2/checkpoint --frames 20000 --out runs/sb3

SB3's PPO learns in the same batched TorchRL env stack as residual PPO (``make_rl_env``: the task's envs
in a ``ParallelEnv``, the frozen VT-MUSE transform), observing ``concat(vt_feature, proprio)``, with no BC
policy. Writes ``<out>/policy/`` (safetensors + JSON, evaluable with recipes/evaluate.py),
``<out>/episodes.csv`` (training episodes) and ``<out>/progress.csv`` (SB3's log). Not resumable: a killed
run starts again.
"""

from __future__ import annotations

import argparse

import torch

import envs
from vtrl.rl.sb3_baseline import train_sb3_ppo


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", required=True, choices=list(envs.TASKS))
    parser.add_argument("--encoder", required=True,
                        help="VT-MUSE encoder checkpoint or run folder (recipes/pretrain.py)")
    parser.add_argument("--frames", type=int, required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--num-envs", type=int, default=2)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--tactile-size", type=int, nargs=2, default=envs.EnvConfig.tactile_shape,
                        metavar=("ROWS", "COLS"), help="tactile image size (default: the suite's)")
    parser.add_argument("--reward", default="sparse", choices=("sparse", "dense"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    env_kwargs = {"image_size": args.image_size, "tactile_shape": list(args.tactile_size)}
    policy = train_sb3_ppo(args.task, args.encoder, args.out, args.frames, num_envs=args.num_envs,
                           env_kwargs=env_kwargs, seed=args.seed, reward_type=args.reward)
    print(f"policy: {policy}")
    return policy


if __name__ == "__main__":
    main()
