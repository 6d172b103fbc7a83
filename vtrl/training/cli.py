"""Every recipe's command line, generated from its typed ``Args`` dataclass (tyro).

Each field is a flag, its docstring the help text. ``--preset NAME`` (a field of ``Args``) loads
``recipes/configs/NAME.toml`` (or a path) into the defaults first, so that ``--help`` shows the values
the preset gives and any flag overrides them. Fields without a default are required flags.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence
from typing import ClassVar, Literal, TypeVar

import tyro

import envs
from encoders.presets import load_preset

T = TypeVar("T")
#: ``--device`` values (``vtrl.training.device.resolve_device``): "auto" is CUDA when torch sees a GPU, else the CPU.
Device = Literal["auto", "cpu", "cuda"]
#: ``--amp`` values (``vtrl.training.device.autocast``): "bf16" autocasts forward passes to bfloat16.
Amp = Literal["none", "bf16"]
#: The metric loggers ``--logger`` chooses from (``vtrl.training.logging.make_logger``: TorchRL's).
LoggerKind = Literal["csv", "tensorboard", "wandb"]


def _preset_name(cls, argv: Sequence[str]) -> str | None:
    """The ``--preset`` value on the command line, else the ``preset`` field's default (None if ``cls`` has none)."""
    field = {f.name: f for f in dataclasses.fields(cls)}.get("preset")
    default = None if field is None or field.default is dataclasses.MISSING else field.default
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False)  # reads --preset alone; tyro the rest
    parser.add_argument("--preset", default=default)
    return parser.parse_known_args(argv)[0].preset


def parse_args(cls: type[T], argv: Sequence[str] | None = None, description: str | None = None) -> T:
    """An instance of the ``Args`` dataclass ``cls`` from ``argv`` (default: ``sys.argv[1:]``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    preset = _preset_name(cls, argv)
    required = {f.name: tyro.MISSING for f in dataclasses.fields(cls)
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING}
    default = load_preset(cls, preset, base=required) if preset else None  # None: the field defaults
    return tyro.cli(cls, args=argv, default=default, description=description)


@dataclasses.dataclass(kw_only=True)
class DeviceArgs:
    """The settings of every recipe that runs torch models: threads, device and precision (a base of its
    ``Args``; ``vtrl.training.device``)."""

    threads: int | None = None
    """torch threads (None: torch's default; pretraining under torchrun: cores / processes)."""
    device: Device = "auto"
    """Where the model trains ("auto": CUDA when torch sees a GPU, else the CPU)."""
    amp: Amp = "none"
    """Forward passes under bfloat16 autocast ("bf16"; also on the CPU, where its speed depends on the CPU's
    bf16 support) or in float32 ("none")."""
    tf32: bool = False
    """CUDA float32 matmuls and convolutions in TF32 (no effect on the CPU)."""


@dataclasses.dataclass(kw_only=True)
class TorchArgs(DeviceArgs):
    """The settings of every recipe that trains: torch threads, device and logger (a base of its ``Args``)."""

    logger: LoggerKind = "csv"
    """Metrics logger (TorchRL's), writing under ``<out>/logs/``: csv, tensorboard (the [tensorboard] extra) or
    wandb (offline; the [wandb] extra; ``wandb sync`` uploads it later)."""
    compile: bool = False
    """``torch.compile`` the networks that run every step (in place: checkpoints are unaffected); the first
    steps compile. Its effect on the CPU: ``BENCHMARKS.md``, "Device path"."""


@dataclasses.dataclass(kw_only=True)
class EvaluationArgs(DeviceArgs):
    """The settings of every recipe that evaluates policies (``vtrl.evaluation.evaluate``): it writes result files,
    not metrics, so it has no logger (a base of its ``Args``)."""

    episodes: int = 100
    """Initial conditions per task (the paper: 100)."""
    workers: int = 2
    """Evaluation processes (1: in this process)."""
    threads: int | None = 1
    """Torch threads of each evaluation process (None: torch's default)."""
    device: Device = "auto"
    """Where the policy and its encoder run ("auto": CUDA when torch sees a GPU; the envs step on the CPU)."""
    n_action_steps: int | None = None
    """Actions executed from each predicted chunk before the next inference, instead of the checkpoint's (None);
    1 re-plans at every step. For act and RL-tuned policies; the checkpoint is not changed, the result file
    records the choice (``vtrl.policies.Execution``)."""
    temporal_ensembling: bool | None = None
    """Temporal ensembling on (True) or off (False) instead of the checkpoint's choice (None); True implies
    n_action_steps 1. For act policies (BC)."""

    def execution(self):
        """The execution these flags choose (a ``vtrl.policies.Execution``), or None: as each checkpoint saved it."""
        from vtrl.policies import Execution  # here: importing this module must not import torch

        execution = Execution(self.n_action_steps, self.temporal_ensembling)
        return None if execution == Execution() else execution


def torch_device(args: DeviceArgs):
    """Set ``args.threads`` (when given) and ``args.tf32``, and return the ``torch.device`` of ``args.device``
    ("auto" resolved; "cuda" checked to exist: ``vtrl.training.device.resolve_device``)."""
    import torch  # here: the collection and expert workers that import this module stay torch-free

    from vtrl.training.device import resolve_device, set_tf32

    if args.threads:
        torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    set_tf32(args.tf32)
    return device


@dataclasses.dataclass(kw_only=True)
class PPOArgs(TorchArgs):
    """The settings residual PPO (recipes/rl.py) and SB3 PPO (recipes/sb3_baseline.py) share, with the same
    defaults, for 10^4 - 10^5 frames on a CPU; SB3's argument in brackets (a base of their ``Args``)."""

    #: Fields a resumed run may change (they do not change what it learns); each recipe adds its own.
    RESUMABLE: ClassVar[tuple[str, ...]] = ("frames", "preset", "threads", "device", "amp", "tf32", "compile",
                                            "logger")

    frames: int
    """Environment steps in all (a resumed run counts what it did), rounded up to whole batches."""
    seed: int = 0
    """Seed of the initial weights, the action sampling and the training envs' initial conditions."""
    threads: int | None = 1
    """Torch threads of the learner (the env workers use 1)."""
    device: Device = "auto"
    """Where the learner trains and the envs' frozen networks (the encoder's ``VTMuseTransform``, residual PPO's
    base policy) run ("auto": CUDA when torch sees a GPU). The envs step on the CPU, and residual PPO's collectors
    act with a CPU copy of the small residual actor; SB3 collects with its one policy on this device, the
    observations moved there every step."""

    # --- envs and collection
    num_envs: int = 2
    """Envs (per collector for residual PPO): one per core here. ResiP: 512-2048 GPU envs."""
    frames_per_batch: int = 1024
    """Frames per iteration (a rollout) over all envs [n_steps = frames_per_batch / num_envs]."""
    reward_type: Literal["sparse", "dense"] = "sparse"
    """"sparse": 1 on success (ResiP); "dense": the task's documented shaping (``envs`` docstrings)."""

    # --- PPO
    epochs: int = 4
    """[n_epochs] SB3: 10; fewer, since 10^4 frames give only ~10 batches."""
    minibatch_size: int = 256
    """[batch_size]: 4 minibatches of a 1024-frame batch."""
    lr: float = 3e-4
    """Adam, constant [learning_rate]. ResiP: 1e-4 over 1e8 frames; a 1e4-1e5 frame CPU budget needs larger steps."""
    gamma: float = 0.99
    """ResiP: 0.999 for ~1000-step episodes; ours last at most 120 steps (a sparse success reward ~100 steps
    ahead is discounted to ~0.37)."""
    gae_lambda: float = 0.95
    """GAE's lambda [gae_lambda]."""
    clip_epsilon: float = 0.2
    """[clip_range]"""
    entropy_coeff: float = 0.0
    """[ent_coef]: exploration from the Gaussian's learnt std only."""
    critic_coeff: float = 0.5
    """[vf_coef]"""
    max_grad_norm: float = 0.5
    """Gradient-norm clip of each step [max_grad_norm]."""

    def __post_init__(self):
        if self.frames_per_batch % self.minibatch_size:
            raise ValueError(f"minibatch_size ({self.minibatch_size}) must divide frames_per_batch "
                             f"({self.frames_per_batch})")
        if self.reward_type not in ("sparse", "dense"):
            raise ValueError(f"reward_type must be 'sparse' or 'dense', got {self.reward_type!r}")

    def settings(self) -> dict:
        """What run.json records and what a resumed run must share (``RESUMABLE`` aside), JSON-ready."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()
                if k not in self.RESUMABLE}


@dataclasses.dataclass(kw_only=True)
class ExpertArgs:
    """The settings of every recipe that runs the scripted experts (a base of its ``Args``)."""

    tasks: list[str] = dataclasses.field(default_factory=lambda: list(envs.registry.BUILTIN_TASKS))
    """Tasks to run: the built-ins or any registered with an expert (``envs.register_task``)."""
    seed: int = 0
    """First seed; episode i of a task uses seed + i."""
    noise: float = 0.1
    """Expert action noise (the collection default)."""
