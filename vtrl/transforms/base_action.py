"""`BaseActionTransform`: a frozen action-chunking policy inside the env, writing ``base_action``.

Residual RL acts on top of a frozen BC policy. Putting that policy in the env, as a transform, makes its
action an observation: the residual actor and the critic read it at every step, and GAE can evaluate the
critic on ``("next", ...)`` states without re-running the base policy. Per env it keeps the chunk being
executed, exactly as ``ACTPolicy.select_action`` does for one env:

    at a reset:   chunk = predict_chunk(obs_0); base_action = chunk[0]                      (index 0)
    each step:    index += 1; if index == n_action_steps: chunk = predict_chunk(obs_t); index = 0
                  base_action = chunk[index]

Envs that reset alone (partial resets in a collector) re-plan alone; the others keep their chunk.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data.tensor_specs import Bounded, TensorSpec
from torchrl.envs.transforms.utils import _get_reset

from vtrl.policies import ACTPolicy
from vtrl.training.device import autocast
from vtrl.transforms.episode_state import EpisodeStateTransform

OUT_KEY = "base_action"


class BaseActionTransform(EpisodeStateTransform):
    """Writes ``base_action`` (*batch, A) float32: the frozen ``policy``'s action for the current observation.

    Args:
        policy: an ``ACTPolicy`` executing ``n_action_steps`` of each predicted chunk (no temporal
            ensembling: its ensembler state is not per env). Put in ``eval()`` mode and frozen.
        out_key: where the action goes.
        amp: "bf16" predicts the chunks under bfloat16 autocast (``vtrl.training.device.autocast``); the actions
            stay float32. The policy runs where its parameters are (move it first to run it elsewhere).

    Place it after every transform that writes an observation the policy reads (``VTMuseTransform`` for
    ``act-vt-muse``). A ``clone()`` starts with no chunks (``EpisodeStateTransform``).
    """

    #: Per env: the chunk being executed (B, n_action_steps, A) and the position of the current action (B,).
    STATE = ("chunk", "index")

    def __init__(self, policy: ACTPolicy, out_key: str = OUT_KEY, amp: str = "none"):
        if not isinstance(policy, ACTPolicy):
            raise TypeError(f"policy: expected an ACTPolicy, found {type(policy).__name__}")
        if policy.config.temporal_ensembling:
            raise ValueError("BaseActionTransform executes action chunks; a policy with temporal_ensembling=True "
                             "keeps one ensembler for all envs: save it with temporal_ensembling=False")
        keys = list(policy.config.observation_keys)
        super().__init__(in_keys=keys, out_keys=[out_key])
        self.policy = policy.eval().requires_grad_(False)
        self.n_action_steps = policy.config.n_action_steps
        autocast("cpu", amp)  # checks amp now, not at the first step
        self.amp = amp

    def train(self, mode: bool = True) -> BaseActionTransform:
        """The transform may switch modes; the frozen policy stays in eval mode (no dropout)."""
        super().train(mode)
        self.policy.eval()
        return self

    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        missing = [k for k in self.in_keys if k not in observation_spec.keys(True, True)]
        if missing:
            raise KeyError(f"BaseActionTransform: the policy reads {self.in_keys}; the env's observation spec lacks "
                           f"{missing} (put VTMuseTransform before it for act-vt-muse)")
        batch, dim = observation_spec.shape, self.policy.config.action_dim
        observation_spec[self.out_keys[0]] = Bounded(-1.0, 1.0, shape=(*batch, dim), dtype=torch.float32,
                                                     device=observation_spec.device)
        return observation_spec

    @torch.no_grad()
    def _plan(self, tensordict: TensorDictBase, rows: torch.Tensor) -> None:
        """Predict a chunk for the envs ``rows`` (R,; maybe none) from their observations in ``tensordict``."""
        if not rows.numel():
            return
        obs = {k: tensordict.get(k).reshape(-1, *tensordict.get(k).shape[tensordict.batch_dims:])[rows]
               for k in self.in_keys}  # (R, ...) each
        with autocast(self.chunk.device, self.amp):
            chunk = self.policy.predict_chunk(obs)[:, : self.n_action_steps]  # (R, n, A)
        self.chunk[rows] = chunk.to(self.chunk.dtype).clamp(-1.0, 1.0)
        self.index[rows] = 0

    def _write(self, tensordict: TensorDictBase) -> TensorDictBase:
        rows = torch.arange(self.index.numel(), device=self.index.device)
        action = self.chunk[rows, self.index]  # (B, A)
        return tensordict.set(self.out_keys[0], action.reshape(*tensordict.batch_size, -1))

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        reset_key = self.parent.reset_keys[0] if self.parent is not None and self.parent.reset_keys else "_reset"
        reset = _get_reset(reset_key, tensordict).reshape(-1)  # (B,)
        if self.batch_shape != tensordict_reset.batch_size:
            if not bool(reset.all()):
                raise RuntimeError(f"BaseActionTransform: the first reset must reset every env, found the mask "
                                   f"{reset.tolist()}")
            self.batch_shape = tensordict_reset.batch_size
            n, device = reset.numel(), next(self.policy.parameters()).device  # where its chunks are predicted
            self.chunk = torch.zeros(n, self.n_action_steps, self.policy.config.action_dim, device=device)
            self.index = torch.zeros(n, dtype=torch.int64, device=device)
        self._plan(tensordict_reset, reset.nonzero().squeeze(-1))
        return self._write(tensordict_reset)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        if self.index is None or next_tensordict.batch_size != self.batch_shape:
            raise RuntimeError("BaseActionTransform: reset the env before stepping it")
        self.index += 1
        self._plan(next_tensordict, (self.index >= self.n_action_steps).nonzero().squeeze(-1))
        return self._write(next_tensordict)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise NotImplementedError("BaseActionTransform is stateful and runs only inside an env (TransformedEnv)")
