"""Refine a BC policy with residual PPO in parallel tactile environments.

    python -m recipes.rl --base runs/bc_vtmuse/checkpoint --task LiftBottle --frames 20000 --out runs/rl

The frozen BC policy (``--base``, any variant) proposes each action; a residual Gaussian actor reading
the VT-MUSE feature, proprioception and the base action adds a = a_base + 0.1 r (zero at the start, so the
first evaluation is the BC policy's). ``--encoder`` gives the feature for bases without one (act-vision,
act-visuotactile). The same command resumes after a kill (from the last iteration). Writes
``<out>/policy/`` (the final policy, evaluable with recipes/evaluate.py), ``<out>/evals/frames_<n>.json``
(evaluations on the fixed initial conditions: the learning curve), ``<out>/episodes.csv`` (training
episodes), ``<out>/checkpoint/`` and ``<out>/logs/``.
"""

from __future__ import annotations

import argparse

import torch

from vtrl.rl.ppo import PPOConfig, ResidualPPO
from encoders.presets import load_preset


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--base", required=True, help="BC policy checkpoint or run folder (recipes/bc.py)")
    parser.add_argument("--task", default=None, help="default: the task the base policy was trained on")
    parser.add_argument("--frames", type=int, required=True, help="environment steps in all (resumes count)")
    parser.add_argument("--out", required=True)
    parser.add_argument("--preset", default="rl_cpu_quick")
    parser.add_argument("--encoder", default=None, help="VT-MUSE checkpoint or run folder (default: the base's)")
    parser.add_argument("--reward", default=None, choices=("sparse", "dense"), help="default: the preset's")
    parser.add_argument("--eval-episodes", type=int, default=None)
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--logger", default="csv", choices=("csv", "tensorboard"))
    parser.add_argument("--threads", type=int, default=1, help="torch threads of the learner (env workers use 1)")
    args = parser.parse_args(argv)

    torch.set_num_threads(args.threads)
    config = load_preset(PPOConfig, args.preset, reward_type=args.reward, eval_episodes=args.eval_episodes,
                         seed=args.seed)
    trainer = ResidualPPO.from_bc(config, args.base, args.out, task=args.task, encoder=args.encoder,
                                  logger=args.logger)
    print(f"residual PPO on {trainer.run.task} over {trainer.run.policy}: {trainer.frames} of {args.frames} frames done")
    policy = trainer.fit(args.frames)
    print(f"policy: {policy}")
    return policy


if __name__ == "__main__":
    main()
