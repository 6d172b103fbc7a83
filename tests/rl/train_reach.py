"""recipes/rl.py on the hidden-goal reach task, as a script (the kill-and-resume test runs it as a subprocess).

    python -m tests.rl.train_reach BC_POLICY OUT FRAMES [LR]

The recipe's envs become the reach envs and its agent is sized for them (2-d feature, proprio and action);
everything else (the BC policy folder, the encoder, the loop, the checkpoints, the saved policy) is the recipe's.
"""

import sys

import vtrl  # noqa: F401
from recipes import rl
from vtrl.rl import ResidualAgent, ResidualConfig

from .reach import make_reach_env

NUM_ENVS = 4


class ReachAgent:
    """Stands in for ``ResidualAgent`` in the recipe: ``for_base`` sizes the agent for the reach task."""

    @staticmethod
    def for_base(base, config: ResidualConfig, vt_feature_dim: int) -> ResidualAgent:
        return ResidualAgent(ResidualConfig(**{**config.to_dict(), "vt_feature_dim": 2, "proprio_dim": 2,
                                               "action_dim": 2}))


def use_reach(patch=setattr) -> None:
    """Point the recipe at the reach envs (``patch``: ``setattr``, or pytest's ``monkeypatch.setattr``)."""
    patch(rl, "make_rl_env", lambda task, encoder, num_envs, *args, **kwargs: make_reach_env(num_envs))
    patch(rl, "ResidualAgent", ReachAgent)


def reach_args(policy, out, frames: int, lr: float = 3e-4) -> rl.Args:
    return rl.Args(policy=str(policy), out=str(out), frames=frames, num_envs=NUM_ENVS, frames_per_batch=1024,
                   minibatch_size=256, lr=lr, gamma=0.95, hidden_sizes=(64, 64), log_std_init=-1.0,
                   eval_at_start=False, eval_every=0)


if __name__ == "__main__":
    use_reach()
    rl.main(reach_args(sys.argv[1], sys.argv[2], int(sys.argv[3]), *map(float, sys.argv[4:])))
