"""Train the reference baseline: Stable-Baselines3 PPO from scratch on a task, on the residual's observation.

    python -m recipes.sb3_baseline --task LiftBottle --encoder runs/enc2 --frames 20480 --out runs/sb3

SB3's PPO learns in the same batched TorchRL env stack as residual PPO (``make_rl_env``: the task's envs
in a ``ParallelEnv``, the frozen VT-MUSE transform; ``TorchRLVecEnv`` puts SB3's interface on it),
observing ``concat(vt_feature, proprio)``, with no BC policy. The settings it shares with residual PPO
(``vtrl.training.cli.PPOArgs``: the same names and defaults) map onto SB3's ``PPO`` arguments. ``--device
cuda`` (or "auto" on a GPU machine) trains and collects with SB3's networks and runs the frozen encoder on the GPU;
a 64 x 64 MLP alone is faster on the CPU than behind GPU transfers. ``--amp bf16`` and ``--compile`` apply to the
frozen encoder (``VTMuseTransform``); SB3's own PPO trains in float32, eagerly.

Reads top to bottom: config -> envs -> model (SB3 ``PPO("MlpPolicy")``) -> resume -> ``model.learn``
with a callback that logs each finished episode and checkpoints after every update -> the policy.

Writes ``<out>/policy/`` (safetensors + JSON, evaluable with recipes/evaluate.py), ``<out>/episodes.csv``
(training episodes), ``<out>/checkpoint/`` (the policy's weights, the optimiser, the step counts and RNG
state, after every update, atomically), ``<out>/logs/from_<frames>/progress.csv`` (SB3's log, one folder
per invocation) and the same scalars through the ``--logger`` under ``<out>/logs/sb3_ppo``. The same
command resumes after a kill, from the last update: the envs restart their episodes on fresh initial
conditions. No pickle anywhere (SB3's own ``save`` pickles; not used).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import CSVOutputFormat, Logger

import envs
from encoders.build import ENCODER_KINDS
from encoders.checkpoint import (check_same_config, find_checkpoint, load_optimizer, load_weights, read_checkpoint,
                                 write_checkpoint)
from vtrl.rl.env import make_rl_env
from vtrl.rl.sb3_policy import ACTIVATIONS, CHECKPOINT_KIND, SB3Policy, StandardizedFeatures, sb3_policy_kwargs
from vtrl.rl.sb3_vec_env import TorchRLVecEnv
from vtrl.run_info import RunInfo
from vtrl.run_lock import locks_out
from vtrl.training.cli import PPOArgs, parse_args, torch_device
from vtrl.training.logging import EpisodeLog, SB3LoggerOutput, make_logger

#: Columns of ``episodes.csv``: one row per finished episode (``frames``: env steps of all envs so far).
EPISODE_COLUMNS = ("frames", "env", "success", "return", "length")


@dataclass
class Args(PPOArgs):
    """SB3 PPO from scratch; defaults for 10^4 - 10^5 frames on a CPU (SB3's defaults unless noted)."""

    RESUMABLE = (*PPOArgs.RESUMABLE, "parallel")

    task: str
    """The task to learn: a built-in or any registered (``envs.register_task``)."""
    encoder: str
    """VT-MUSE encoder checkpoint or run folder (recipes/pretrain.py)."""
    out: str
    """The run folder; a folder with a checkpoint/ resumes."""
    preset: str = "sb3_cpu_quick"
    """Preset (recipes/configs/<name>.toml) or TOML path: the defaults of the settings below."""

    # --- envs
    parallel: bool = True
    """Envs in worker processes (``ParallelEnv``); False: in this process (``SerialEnv``)."""
    image_size: int = 64
    """Camera size; the encoder's (and the BC policies') observation sizes."""
    tactile_shape: tuple[int, int] = envs.EnvConfig.tactile_shape
    """(rows, cols) of the tactile images: the encoder's."""

    # --- the policy (SB3's MlpPolicy defaults, written out so that config.json records them)
    hidden_sizes: tuple[int, ...] = (64, 64)
    """[net_arch] of the actor and of the critic (separate networks)."""
    activation: str = "Tanh"
    """[activation_fn], a ``torch.nn`` class name (``ACTIVATIONS``)."""
    log_std_init: float = 0.0
    """[log_std_init] Initial log sigma of the Gaussian actor."""
    ortho_init: bool = True
    """[ortho_init] Orthogonal initial weights (SB3's gains)."""
    standardize: bool = True
    """Standardise the observation by its running statistics (``vtrl.rl.sb3_policy.StandardizedFeatures``),
    as the residual's inputs are. Departure from SB3's MlpPolicy, which feeds it raw: the feature and
    proprioception entries differ in scale by orders of magnitude."""

    def __post_init__(self):
        super().__post_init__()
        self.hidden_sizes, self.tactile_shape = tuple(self.hidden_sizes), tuple(self.tactile_shape)
        if self.frames_per_batch % self.num_envs:
            raise ValueError(f"frames_per_batch ({self.frames_per_batch}) must be a multiple of num_envs "
                             f"({self.num_envs}): every env steps the same number of times per rollout")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation: expected one of {sorted(ACTIVATIONS)}, found {self.activation!r}")

    def policy_kwargs(self) -> dict:
        """``ActorCriticPolicy`` keyword arguments in JSON form (the saved policy's config)."""
        return {"net_arch": {"pi": list(self.hidden_sizes), "vf": list(self.hidden_sizes)},
                "activation_fn": self.activation, "log_std_init": self.log_std_init, "ortho_init": self.ortho_init,
                "standardize": self.standardize}


class Progress(BaseCallback):
    """One ``episodes`` row per finished episode; after every update the observation statistics take that
    rollout in (with ``standardize``), then the checkpoint (``save()``)."""

    def __init__(self, episodes: EpisodeLog, save):
        super().__init__()
        self.episodes, self.save = episodes, save
        self.rollout = None  # (n_steps, num_envs, D): the last rollout's observations, until its update is done

    def _on_step(self) -> bool:
        self.episodes.write((self.num_timesteps, i, int(info["is_success"]), info["episode"]["r"], info["episode"]["l"])
                            for i, info in enumerate(self.locals["infos"]) if "episode" in info)
        return True

    def _on_rollout_end(self) -> None:  # before its update
        self.rollout = self.model.rollout_buffer.observations.copy()

    def _on_rollout_start(self) -> None:  # after the previous rollout's update
        if self.rollout is not None:
            self._after_update()
            self.save()

    def _on_training_end(self) -> None:
        if self.rollout is not None:
            self._after_update()

    def _after_update(self) -> None:
        extractor = self.model.policy.features_extractor
        if isinstance(extractor, StandardizedFeatures):
            extractor.update(self.rollout)
        self.rollout = None


@locks_out
def main(args: Args) -> Path:
    """Train; returns the policy folder ``<out>/policy``."""
    # ---------------------------------------------------------------- config
    if args.frames < 1:
        raise ValueError(f"--frames: expected a positive number of environment steps, found {args.frames}")
    device = torch_device(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    encoder = find_checkpoint(args.encoder, ENCODER_KINDS).resolve()
    # run.json's env holds the observation sizes without the reward type (in settings), so that evaluation
    # scores every method with the tasks' default (sparse) return.
    env_kwargs = {"image_size": args.image_size, "tactile_shape": list(args.tactile_shape)}
    policy_kwargs = args.policy_kwargs()
    run = RunInfo(stage="sb3", seed=args.seed, settings=args.settings(), task=args.task, encoder=str(encoder),
                  env=env_kwargs)

    # ---------------------------------------------------------------- envs
    vec_env = TorchRLVecEnv(make_rl_env(args.task, str(encoder), args.num_envs,
                                        {**env_kwargs, "reward_type": args.reward_type}, parallel=args.parallel,
                                        device=device, amp=args.amp, compile=args.compile))

    # ---------------------------------------------------------------- model
    model = PPO("MlpPolicy", vec_env, seed=args.seed, n_steps=args.frames_per_batch // args.num_envs,
                batch_size=args.minibatch_size, n_epochs=args.epochs, learning_rate=args.lr, gamma=args.gamma,
                gae_lambda=args.gae_lambda, clip_range=args.clip_epsilon, ent_coef=args.entropy_coeff,
                vf_coef=args.critic_coeff, max_grad_norm=args.max_grad_norm, device=device, verbose=0,
                policy_kwargs=sb3_policy_kwargs(policy_kwargs))
    policy = SB3Policy.from_model(model, policy_kwargs)

    # ---------------------------------------------------------------- resume
    if (out / "checkpoint").exists():
        ckpt = read_checkpoint(out / "checkpoint", CHECKPOINT_KIND)
        check_same_config(args.settings(), ckpt.trainer["args"], f"{ckpt.path} was written with other SB3 "
                          "settings than this run's (expected)", "Use another --out, or the same preset")
        load_weights(model.policy, ckpt.tensors, str(ckpt.path))
        load_optimizer(ckpt, model.policy.optimizer)
        model.num_timesteps, model._n_updates = ckpt.trainer["frames"], ckpt.trainer["updates"]
        torch.set_rng_state(torch.tensor(ckpt.trainer["torch_rng"], dtype=torch.uint8))
        keys, pos, has_gauss, cached = ckpt.trainer["numpy_rng"]
        np.random.set_state(("MT19937", np.array(keys, dtype=np.uint32), pos, has_gauss, cached))
        vec_env.seed(args.seed + model.num_timesteps)  # fresh initial conditions for the restarted episodes
    start = model.num_timesteps
    run = dataclasses.replace(run, resumed_at=start)
    run.write(out)
    log_dir = out / "logs" / f"from_{start:08d}"
    log_dir.mkdir(parents=True, exist_ok=True)
    model.set_logger(Logger(str(log_dir), [CSVOutputFormat(str(log_dir / "progress.csv")),
                                           SB3LoggerOutput(make_logger(args.logger, out / "logs", "sb3_ppo"))]))
    print(f"SB3 PPO on {args.task}: {start} of {args.frames} frames done")

    def save() -> None:
        _, keys, pos, has_gauss, cached = np.random.get_state()  # SB3 shuffles minibatches with numpy's
        state = {"frames": model.num_timesteps, "updates": model._n_updates, "args": args.settings(),
                 "torch_rng": torch.get_rng_state().tolist(),
                 "numpy_rng": [keys.tolist(), int(pos), int(has_gauss), float(cached)]}
        write_checkpoint(out / "checkpoint", CHECKPOINT_KIND, policy.checkpoint_config(), model.policy.state_dict(),
                         optimizer=model.policy.optimizer, trainer=state,
                         beside=[dataclasses.replace(run, frames=model.num_timesteps).write])

    # ---------------------------------------------------------------- the loop (SB3's)
    episodes = EpisodeLog(out / "episodes.csv", EPISODE_COLUMNS, start)
    try:
        if start < args.frames:
            model.learn(total_timesteps=args.frames - start, callback=Progress(episodes, save),
                        reset_num_timesteps=False)
            save()
    finally:
        episodes.close()
        model.logger.close()  # SB3 never closes the files of a logger it is given
        vec_env.close()
    run = dataclasses.replace(run, frames=int(model.num_timesteps))
    run.write(out)
    folder = policy.save_pretrained(out / "policy", beside=[run.write])
    print(f"policy: {folder}")
    return folder


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
