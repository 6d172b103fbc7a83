"""The residual policy: a Gaussian correction on top of a frozen BC policy (ResiP), and its critic.

    a = clip(a_base + alpha * r, -1, 1),     r ~ N(mu(s), diag(sigma^2)),     s = (vt_feature, proprio, a_base)

``a_base`` comes from the env (``BaseActionTransform``), so the actor, the critic and GAE all read it as an
observation. PPO's ratio is taken on ``r`` (the key ``residual``); the clip to the action box is the env's.
At initialisation mu's last layer is zero, so the deterministic policy *is* the BC policy, and sigma is
state-independent and small (``log_std_init``), so that exploration starts close to it.

Inputs are normalised without learnt parameters: ``vt_feature`` and ``proprio`` by running means and
variances of what the agent has seen (ResiP's running normaliser; SB3's ``VecNormalize`` clip at +-10),
which PPO updates between iterations and which are saved with the agent; ``a_base`` is already in [-1, 1].
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from envs import PROPRIO_DIM

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import Tensor, nn
from torchrl.modules import MLP, IndependentNormal, ProbabilisticActor, ValueOperator

from encoders.checkpoint import check_weights_fit, read_checkpoint, write_checkpoint
from vtrl.policies import ACTPolicy, Execution
from vtrl.policies.normalization import RunningMeanStd
from vtrl.transforms import BaseActionTransform

#: Checkpoint kinds: the deployable policy (the agent, with its BC base in ``base/``) and the agent alone
#: (what residual PPO resumes from).
CHECKPOINT_KIND, AGENT_KIND = "residual", "residual-agent"
BASE_FOLDER = "base"
OBSERVATION_KEYS = ("vt_feature", "proprio", "base_action")
RESIDUAL_KEY = "residual"
LOG_PROB_KEY = "residual_log_prob"


@dataclass
class ResidualConfig:
    """The residual actor and critic (ResiP's settings where they apply)."""

    hidden_sizes: tuple[int, ...] = (256, 256)
    """MLP widths of the actor and of the critic (separate networks; Tanh activations)."""
    residual_scale: float = 0.1
    """alpha in a = a_base + alpha * r: ResiP and ResFiT use 0.1."""
    log_std_init: float = -2.0
    """Initial log sigma of r (state-independent, learnt). ResiP: -2 to -3.5 over 1e8 GPU frames; we take
    the top of that range because our CPU budgets are 1e4-1e5 frames and need exploration to show."""
    vt_feature_dim: int = 512
    proprio_dim: int = PROPRIO_DIM
    action_dim: int = 7

    def __post_init__(self):
        self.hidden_sizes = tuple(int(h) for h in self.hidden_sizes)
        if not self.hidden_sizes or min(self.hidden_sizes) < 1:
            raise ValueError(f"hidden_sizes must be positive widths, got {self.hidden_sizes}")
        if not self.residual_scale > 0:
            raise ValueError(f"residual_scale must be > 0, got {self.residual_scale}")

    @property
    def input_dim(self) -> int:
        return self.vt_feature_dim + self.proprio_dim + self.action_dim

    def to_dict(self) -> dict[str, Any]:
        values = asdict(self)
        values["hidden_sizes"] = list(self.hidden_sizes)
        return values


class ResidualInputs(RunningMeanStd):
    """(vt_feature, proprio, base_action) -> one input vector (*, vt + P + A): the state normalised by its running
    statistics (``update``), clipped to +-``clip``; the base action as it is."""

    def __init__(self, config: ResidualConfig, clip: float = 10.0, eps: float = 1e-8):
        super().__init__(config.vt_feature_dim + config.proprio_dim)
        self.config, self.clip, self.eps = config, clip, eps

    def update(self, vt_feature: Tensor, proprio: Tensor) -> None:
        """Merge a batch of states (*, vt) and (*, P) into the running statistics."""
        super().update(torch.cat([vt_feature, proprio], dim=-1))  # (*, vt + P)

    def forward(self, vt_feature: Tensor, proprio: Tensor, base_action: Tensor) -> Tensor:
        state = torch.cat([vt_feature, proprio], dim=-1)  # (*, vt + P)
        state = ((state - self.mean) / (self.var + self.eps).sqrt()).clamp(-self.clip, self.clip)
        return torch.cat([state, base_action], dim=-1)  # (*, vt + P + A)


class ResidualActorNet(nn.Module):
    """Inputs -> (loc, scale) of r, each (*, A); loc's last layer starts at zero, scale is state-independent."""

    def __init__(self, config: ResidualConfig, inputs: ResidualInputs):
        super().__init__()
        self.inputs = inputs
        self.mlp = MLP(config.input_dim, config.action_dim, num_cells=config.hidden_sizes, activation_class=nn.Tanh)
        nn.init.zeros_(self.mlp[-1].weight)
        nn.init.zeros_(self.mlp[-1].bias)
        self.log_std = nn.Parameter(torch.full((config.action_dim,), float(config.log_std_init)))

    def forward(self, vt_feature: Tensor, proprio: Tensor, base_action: Tensor) -> tuple[Tensor, Tensor]:
        loc = self.mlp(self.inputs(vt_feature, proprio, base_action))  # (*, A)
        return loc, self.log_std.exp().expand_as(loc)


class CriticNet(nn.Module):
    """Inputs -> V(s), (*, 1)."""

    def __init__(self, config: ResidualConfig, inputs: ResidualInputs):
        super().__init__()
        self.inputs = inputs
        self.mlp = MLP(config.input_dim, 1, num_cells=config.hidden_sizes, activation_class=nn.Tanh)

    def forward(self, vt_feature: Tensor, proprio: Tensor, base_action: Tensor) -> Tensor:
        return self.mlp(self.inputs(vt_feature, proprio, base_action))  # (*, 1)


class Combine(nn.Module):
    """(a_base, r) -> clip(a_base + alpha * r, -1, 1)."""

    def __init__(self, scale: float):
        super().__init__()
        self.scale = scale

    def forward(self, base_action: Tensor, residual: Tensor) -> Tensor:
        return (base_action + self.scale * residual).clamp(-1.0, 1.0)  # (*, A)


class ResidualAgent(nn.Module):
    """The trainable part: actor (``actor``, a TorchRL ``ProbabilisticActor`` writing ``residual`` and its
    log-prob), critic (``critic``, writing ``state_value``) and the acting policy (``policy``: actor, then
    ``action`` = a_base + alpha * r), as PPO and the collectors expect them."""

    def __init__(self, config: ResidualConfig):
        super().__init__()
        self.config = config
        inputs = ResidualInputs(config)
        self.actor_net = ResidualActorNet(config, inputs)
        self.critic_net = CriticNet(config, inputs)
        keys = list(OBSERVATION_KEYS)
        self.actor = ProbabilisticActor(
            TensorDictModule(self.actor_net, in_keys=keys, out_keys=["loc", "scale"]),
            in_keys=["loc", "scale"], out_keys=[RESIDUAL_KEY], distribution_class=IndependentNormal,
            return_log_prob=True, log_prob_key=LOG_PROB_KEY)
        self.critic = ValueOperator(self.critic_net, in_keys=keys)
        self.policy = TensorDictSequential(
            self.actor, TensorDictModule(Combine(config.residual_scale), in_keys=["base_action", RESIDUAL_KEY],
                                         out_keys=["action"]))

    def tensors(self) -> dict[str, Tensor]:
        """Every weight and buffer once (the TorchRL wrappers and the shared inputs alias them), for saving."""
        return {**{f"actor.{k}": v for k, v in self.actor_net.state_dict().items()},
                **{f"critic.{k}": v for k, v in self.critic_net.mlp.state_dict().items()}}

    def load_tensors(self, tensors: Mapping[str, Tensor], source: str = "the checkpoint") -> None:
        """Load what ``tensors()`` wrote, strictly; the error names the missing, unexpected and misshapen entries."""
        check_weights_fit(self.tensors(), dict(tensors), source, "the residual agent its config describes")
        self.actor_net.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("actor.")})
        self.critic_net.mlp.load_state_dict({k[7:]: v for k, v in tensors.items() if k.startswith("critic.")})

    def update_statistics(self, data) -> None:
        """Fold the states of a collected batch (a TensorDict) into the input normaliser."""
        self.actor_net.inputs.update(data.get("vt_feature"), data.get("proprio"))

    @classmethod
    def for_base(cls, base: ACTPolicy, config: ResidualConfig | None = None, vt_feature_dim: int | None = None
                 ) -> ResidualAgent:
        """An agent sized for ``base`` (its proprio and action sizes) and a ``vt_feature_dim``-d encoder
        (default: the base's own, for act-vt-muse)."""
        values = (config or ResidualConfig()).to_dict()
        values.update(proprio_dim=base.config.proprio_dim, action_dim=base.config.action_dim,
                      vt_feature_dim=vt_feature_dim or base.config.vt_feature_dim)
        return cls(ResidualConfig(**values))


class ResidualPolicy(nn.Module):
    """The deployable RL-tuned policy: the frozen BC ``base`` (run in the env by ``BaseActionTransform``) and
    the residual ``agent``, acting deterministically (r = mu(s)). Follows the evaluation protocol:
    ``observation_keys``, ``env_transforms()``, ``reset()``, ``select_action(obs)``, save/load."""

    def __init__(self, base: ACTPolicy, agent: ResidualAgent):
        super().__init__()
        self.base = base.eval().requires_grad_(False)
        self.agent = agent
        self.config = agent.config

    observation_keys = OBSERVATION_KEYS

    def env_transforms(self) -> list:
        """Transforms evaluation appends after ``VTMuseTransform``: the base policy, writing ``base_action``."""
        return [BaseActionTransform(self.base)]

    def reset(self) -> None:
        """Nothing to forget: the base policy's chunk state lives in its env transform."""

    def with_execution(self, execution: Execution) -> ResidualPolicy:
        """The base policy executes its chunks as ``execution`` says (``ACTPolicy.with_execution``; in place,
        returns ``self``). Temporal ensembling is refused: ``BaseActionTransform`` executes chunks."""
        if execution.temporal_ensembling:
            raise ValueError("temporal ensembling: an RL-tuned policy's base runs in BaseActionTransform, which "
                             "executes action chunks; choose its execution with n_action_steps instead")
        self.base.with_execution(execution)
        return self

    def execution(self) -> dict[str, Any]:
        """How the base policy executes its chunks (a result file records it)."""
        return self.base.execution()

    @torch.no_grad()
    def select_action(self, obs: Mapping[str, Any]) -> Tensor:
        """clip(a_base + alpha * mu(s), -1, 1), (A,) or (B, A)."""
        missing = [k for k in OBSERVATION_KEYS if k not in obs]
        if missing:
            raise KeyError(f"the residual policy reads {list(OBSERVATION_KEYS)}; missing {missing} (build the env "
                           "with env_transforms() after the VTMuseTransform)")
        x = [torch.as_tensor(obs[k]).float() for k in OBSERVATION_KEYS]
        loc, _ = self.agent.actor_net(*x)  # (*, A)
        return (x[2] + self.config.residual_scale * loc).clamp(-1.0, 1.0)

    def save_pretrained(self, folder: str | Path, beside: Sequence[Callable[[Path], object]] = ()) -> Path:
        """Publish the checkpoint folder (``encoders.checkpoint``) of the agent, with ``base/`` (the BC policy) and
        what ``beside`` writes (a run.json) inside it: self-contained."""
        return write_checkpoint(folder, CHECKPOINT_KIND, self.config.to_dict(), self.agent.tensors(),
                                beside=[lambda tmp: self.base.save_pretrained(tmp / BASE_FOLDER), *beside])

    @classmethod
    def from_pretrained(cls, folder: str | Path) -> ResidualPolicy:
        """The policy saved in ``folder`` (or in the run folder ``folder``), in ``eval()`` mode."""
        ckpt = read_checkpoint(folder, CHECKPOINT_KIND)
        agent = ResidualAgent(ResidualConfig(**ckpt.config))
        agent.load_tensors(ckpt.tensors, str(ckpt.path))
        return cls(ACTPolicy.from_pretrained(ckpt.path / BASE_FOLDER), agent).eval()
