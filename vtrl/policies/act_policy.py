"""The runtime ACT policy: normalisation, training loss, action queue / temporal ensembling, I/O.

The network (``act_network.ACTNetwork``) only sees normalised tensors; this module turns raw
observations (uint8 images, float proprio) into them and normalised action chunks back into actions.

    policy = ACTPolicy(config, stats=vtrl.bc.normalization_stats(...))   # {key: {"mean", "std"}}, every input + action
    loss, logs = policy(batch)                  # training: L1 (padding masked) + kl_weight * KL
    policy.eval(); policy.reset()               # at every episode start
    action = policy.select_action(obs)          # (7,) or (B, 7)
    policy.save_pretrained("runs/act")          # a checkpoint folder (encoders.checkpoint)
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from encoders.checkpoint import check_same_config, load_weights, read_checkpoint, write_checkpoint
from vtrl.policies.act_config import ACTConfig, Execution
from vtrl.policies.act_network import ACTNetwork
from vtrl.policies.normalization import Normalizer
from vtrl.policies.temporal_ensembler import TemporalEnsembler

CHECKPOINT_KIND = "act"
IMAGE_KEYS = ("rgb", "tactile_left", "tactile_right")


class ACTPolicy(nn.Module):
    """ACT with a CVAE, and (variant ``act-vt-muse``) gated cross-attention to the VT-MUSE memory.

    Every input the policy reads and the action are standardised with dataset statistics (LeRobot's
    convention: mean / std per dimension for ``proprio``, ``vt_feature`` and ``action``, per channel
    for the images, in the [0, 1] units the network sees). ``stats``: ``{key: {"mean", "std"}}``
    (array-likes) for every key of ``normalized_keys``; they are stored as buffers and saved with the
    checkpoint. Without them (``None``) the policy runs only after ``set_normalization`` or when built
    by ``from_pretrained``.
    """

    def __init__(self, config: ACTConfig, stats: Mapping[str, Mapping[str, Any]] | None = None):
        super().__init__()
        self.config = config
        self.network = ACTNetwork(config)
        # One buffer pair per standardised key, as attributes <key>_normalizer (their state-dict names).
        for key, shape in self.normalized_keys.items():
            setattr(self, f"{key}_normalizer", Normalizer(key, shape, config.norm_std_min))
        if stats is not None:
            self.set_normalization(stats)
        self._action_queue: deque[Tensor] = deque()
        self._queue_unbatched = False
        self._ensembler = (
            TemporalEnsembler(config.temporal_ensemble_coeff, config.chunk_size) if config.temporal_ensembling else None
        )

    # --- Normalisation ----------------------------------------------------------------------------
    @property
    def normalized_keys(self) -> dict[str, tuple[int, ...]]:
        """``config.normalized_keys``: each standardised key -> its statistics' shape."""
        return self.config.normalized_keys

    def normalizer(self, key: str) -> Normalizer:
        return getattr(self, f"{key}_normalizer")

    def set_normalization(self, stats: Mapping[str, Mapping[str, Any]]) -> None:
        """Copy dataset statistics in (see the class docstring for the layout)."""
        wanted = list(self.normalized_keys)
        bad = [k for k in wanted if k not in stats or not {"mean", "std"} <= set(stats[k])]
        if bad:
            raise KeyError(f"stats must hold 'mean' and 'std' for each of {wanted} (variant {self.config.variant!r}); "
                           f"{bad} are missing or incomplete in the keys given, {sorted(stats)}. Compute them with "
                           "vtrl.bc.normalization_stats")
        for key in wanted:
            self.normalizer(key).set(stats[key]["mean"], stats[key]["std"])

    def _device(self) -> torch.device:
        return self.network.action_out.weight.device

    def _inputs(self, obs: Mapping[str, Any]) -> tuple[dict[str, Tensor], bool]:
        """Raw observations -> batched network inputs, and whether ``obs`` was a single observation."""
        missing = [k for k in self.config.observation_keys if k not in obs]
        if missing:
            raise KeyError(
                f"variant {self.config.variant!r} reads {list(self.config.observation_keys)}; missing {missing}"
            )
        device = self._device()
        proprio = torch.as_tensor(obs["proprio"], device=device)
        unbatched = proprio.ndim == 1
        inputs: dict[str, Tensor] = {}
        for key in self.config.observation_keys:
            value = torch.as_tensor(obs[key], device=device)
            if unbatched:
                value = value[None]
            if key in IMAGE_KEYS:
                if value.dtype != torch.uint8 or value.ndim != 4 or value.shape[-1] != 3:
                    raise ValueError(
                        f"{key} must be uint8 (B, H, W, 3) or (H, W, 3), got {value.dtype} {tuple(value.shape)}"
                    )
                inputs[key] = value.permute(0, 3, 1, 2).float() / 255.0  # (B, 3, H, W) in [0, 1]
            else:
                dim = self.config.proprio_dim if key == "proprio" else self.config.vt_feature_dim
                if value.ndim != 2 or value.shape[-1] != dim:
                    raise ValueError(f"{key} must be ({dim},) or (B, {dim}), got {tuple(value.shape)}")
                inputs[key] = value.float()
        batch = inputs["proprio"].shape[0]
        for key, value in inputs.items():
            if value.shape[0] != batch:
                raise ValueError(f"{key} has batch size {value.shape[0]}, proprio has {batch}")
        # (B, P), (B, Z), (B, 3, H, W): every input standardised with its dataset statistics
        inputs = {key: self.normalizer(key).normalize(value) for key, value in inputs.items()}
        return inputs, unbatched

    # --- Training ---------------------------------------------------------------------------------
    def forward(self, batch: Mapping[str, Any]) -> tuple[Tensor, dict[str, float]]:
        """Training loss on a batch of observations + ``action`` (B, K, A) + ``action_is_pad`` (B, K).

        Loss = L1 over the non-padded steps (normalised actions) + kl_weight * KL(q(z | obs, A) || N(0, I)),
        the KL summed over latent dimensions and averaged over the batch (ACT). Departure: LeRobot
        averages the masked L1 over all entries, padded ones included, so heavily padded batches
        weigh less; we average over the non-padded entries only.
        """
        for key in ("action", "action_is_pad"):
            if key not in batch:
                raise KeyError(f"a training batch needs {key!r} (see the class docstring); got {list(batch.keys())}")
        inputs, unbatched = self._inputs(batch)
        if unbatched:
            raise ValueError("forward expects a batch; got a single observation (proprio of shape (P,))")
        device = self._device()
        action = torch.as_tensor(batch["action"], device=device).float()  # (B, K, A)
        is_pad = torch.as_tensor(batch["action_is_pad"], device=device).bool()  # (B, K)
        expected = (inputs["proprio"].shape[0], self.config.chunk_size, self.config.action_dim)
        if tuple(action.shape) != expected or tuple(is_pad.shape) != expected[:2]:
            raise ValueError(
                f"action must be {expected} and action_is_pad {expected[:2]} (chunk_size = {self.config.chunk_size}), "
                f"got {tuple(action.shape)} and {tuple(is_pad.shape)}"
            )
        target = self.action_normalizer.normalize(action)  # (B, K, A)
        predicted, posterior = self.network(inputs, target, is_pad)  # (B, K, A)
        valid = (~is_pad)[..., None].to(predicted.dtype)  # (B, K, 1)
        l1 = ((predicted - target).abs() * valid).sum() / (valid.sum() * self.config.action_dim).clamp_min(1.0)
        if posterior is not None:
            mu, log_sigma_x2 = posterior  # (B, latent) each
            kl = (-0.5 * (1 + log_sigma_x2 - mu.pow(2) - log_sigma_x2.exp())).sum(-1).mean()
        else:
            kl = l1.new_zeros(())
        loss = l1 + self.config.kl_weight * kl
        return loss, {"l1_loss": l1.item(), "kl_loss": kl.item(), "loss": loss.item()}

    def make_optimizer(self) -> torch.optim.AdamW:
        """AdamW with the config's learning rate and weight decay (ACT's optimiser)."""
        return torch.optim.AdamW(
            self.parameters(), lr=self.config.optimizer_lr, weight_decay=self.config.optimizer_weight_decay
        )

    # --- Inference --------------------------------------------------------------------------------
    @property
    def observation_keys(self) -> tuple[str, ...]:
        """The observation keys ``select_action`` reads (the evaluation protocol, ``vtrl.evaluation``)."""
        return self.config.observation_keys

    def env_transforms(self) -> list:
        """Transforms evaluation appends after the VT-MUSE transform: none, ACT reads the env's own keys."""
        return []

    def reset(self) -> None:
        """Forget queued and ensembled actions; call at the start of every episode."""
        self._action_queue.clear()
        if self._ensembler is not None:
            self._ensembler.reset()

    def _predict(self, obs: Mapping[str, Any]) -> tuple[Tensor, bool]:
        inputs, unbatched = self._inputs(obs)
        predicted, _ = self.network(inputs)  # (B, K, A) normalised, z = 0
        return self.action_normalizer.unnormalize(predicted), unbatched

    @torch.no_grad()
    def predict_chunk(self, obs: Mapping[str, Any]) -> Tensor:
        """The next K actions (B, K, A), or (K, A) for a single observation; z = 0 (ACT's inference).
        Deterministic in ``eval()`` mode (in ``train()`` mode dropout stays on)."""
        chunk, unbatched = self._predict(obs)
        return chunk[0] if unbatched else chunk

    @torch.no_grad()
    def select_action(self, obs: Mapping[str, Any]) -> Tensor:
        """The action to execute now, (A,) or (B, A).

        With temporal ensembling a chunk is predicted at every step and ensembled; otherwise a chunk is
        predicted when the queue is empty and its first ``n_action_steps`` actions are queued.
        """
        if self._ensembler is not None:
            chunk, unbatched = self._predict(obs)  # (B, K, A)
            action = self._ensembler.update(chunk)  # (B, A)
            return action[0] if unbatched else action
        if not self._action_queue:
            chunk, unbatched = self._predict(obs)  # (B, K, A)
            self._action_queue.extend(chunk[:, : self.config.n_action_steps].unbind(1))  # n x (B, A)
            self._queue_unbatched = unbatched
        proprio = torch.as_tensor(obs["proprio"])
        unbatched = proprio.ndim == 1
        batch = 1 if unbatched else proprio.shape[0]
        if unbatched != self._queue_unbatched or self._action_queue[0].shape[0] != batch:
            raise ValueError(
                f"the observation's batch shape {tuple(proprio.shape[:-1])} differs from the one the queued actions "
                "were planned for; call reset() when the number of environments changes"
            )
        action = self._action_queue.popleft()  # (B, A)
        return action[0] if unbatched else action

    def with_execution(self, execution: Execution) -> ACTPolicy:
        """Execute chunks as ``execution`` says from now on (in place; returns ``self``): the config's
        ``n_action_steps`` and ``temporal_ensembling`` change, the weights do not, and no checkpoint is touched.
        Forgets any queued or ensembled actions."""
        self.config = execution.apply(self.config)
        self._ensembler = (TemporalEnsembler(self.config.temporal_ensemble_coeff, self.config.chunk_size)
                           if self.config.temporal_ensembling else None)
        self.reset()
        return self

    def execution(self) -> dict[str, Any]:
        """How this policy executes its chunks (a result file records it)."""
        return {"n_action_steps": self.config.n_action_steps, "temporal_ensembling": self.config.temporal_ensembling}

    @torch.no_grad()
    def tactile_tokens(self, obs: Mapping[str, Any]) -> Tensor:
        """The tactile tokens the observation encoder reads (before their positions are added), (B, ht * 2wt, D),
        of raw observations as ``select_action`` takes them (batched); for the variants that read touch."""
        if not self.config.uses_tactile:
            raise ValueError(f"variant {self.config.variant!r} reads no tactile images, so it has no tactile tokens; "
                             f"use an act-visuotactile or act-vt-muse policy")
        inputs, _ = self._inputs(obs)
        return self.network.tactile_map(inputs).flatten(2).transpose(1, 2)  # (B, ht * 2wt, D)

    # --- Save / load ------------------------------------------------------------------------------
    def save_pretrained(self, folder: str | Path, optimizer: torch.optim.Optimizer | None = None,
                        trainer: dict | None = None, beside: Sequence[Callable[[Path], object]] = ()) -> Path:
        """Publish the checkpoint folder (``encoders.checkpoint``): config, weights and normalisation statistics;
        ``optimizer``, ``trainer`` and ``beside`` go to ``write_checkpoint`` (a training run's state, run.json)."""
        return write_checkpoint(folder, CHECKPOINT_KIND, self.config.to_dict(), self.state_dict(), optimizer=optimizer,
                                trainer=trainer, beside=beside)

    @classmethod
    def from_pretrained(cls, folder: str | Path, expected_config: ACTConfig | None = None) -> ACTPolicy:
        """The policy saved in ``folder`` (or in the run folder ``folder``), in ``eval()`` mode. With
        ``expected_config`` the stored config must equal it (the error lists each differing field)."""
        ckpt = read_checkpoint(folder, CHECKPOINT_KIND)
        config = ACTConfig.from_dict(ckpt.config)
        if expected_config is not None:
            check_same_config(expected_config.to_dict(), config.to_dict(), f"{ckpt.path} holds a policy with a "
                              f"different config", "Load it without expected_config, or pass the config it was "
                              f"trained with")
        policy = cls(config)
        absent = [k for k in policy.normalized_keys if f"{k}_normalizer.mean" not in ckpt.tensors]
        if absent:
            raise ValueError(
                f"{ckpt.path} has no normalisation statistics for {absent}: it was saved before every policy input "
                "was standardised (vtrl issue 11). The statistics cannot be recovered from the weights: retrain the "
                "policy with recipes/bc.py"
            )
        return load_weights(policy, ckpt.tensors, str(ckpt.path)).eval()
