"""Stage I, cross-modal temporal alignment: the two frame encoders and the token embeddings, trained by

    L_Stage1 = lambda_cross L_cross(v~, h~) + lambda_temp L_temp(s) + lambda_cons L_cons(s^(1), s^(2)).

L_cross and L_temp use the unmasked window; L_cons compares the states of two independent random
visual masks (each drops ``consistency_mask_ratio`` of every frame's ViT patches). The tactile tokens
are shared by the three views. With pretrained ViTs only their last ``trainable_blocks`` blocks train.

For the "Stage I only" ablation the model is also a deployable encoder: its feature is the mean of the
states s_i over the whole window (no Stage II, so nothing is masked), of size ``token_dim``.
"""

from __future__ import annotations

import torch

from encoders.config import VTMuseConfig
from encoders.losses import cross_modal_loss, mask_consistency_loss, state, temporal_contrast_loss
from encoders.tokens import FrameTokens
from encoders.window import flat_frames, read_window


class Stage1Model(FrameTokens):
    """Frame encoders + embeddings (``FrameTokens``, shared with ``VTMuseEncoder``, so Stage II starts from them)."""

    @property
    def feature_dim(self) -> int:
        return self.cfg.token_dim

    def visual_tokens(self, rgb: torch.Tensor, keep: torch.Tensor | None = None) -> torch.Tensor:
        """(B, L, H, W, 3) uint8, optional kept patches (B, L, n_keep) -> v~ (B, L, D)."""
        B, L = rgb.shape[:2]
        v = self.visual(flat_frames(rgb), None if keep is None else flat_frames(keep))  # (B * L, D)
        return self.embed.visual(v.view(B, L, -1))  # (B, L, D)

    def tactile_tokens(self, left: torch.Tensor, right: torch.Tensor) -> torch.Tensor:
        """(B, L, h, w, 3) uint8 x 2 -> h~ (B, L, D)."""
        B, L = left.shape[:2]
        return self.embed.tactile(self.tactile(flat_frames(left), flat_frames(right)).view(B, L, -1))  # (B, L, D)

    def forward(self, batch, gather: bool = False, masks: tuple[torch.Tensor, torch.Tensor] | None = None,
                generator: torch.Generator | None = None) -> tuple[torch.Tensor, dict[str, float]]:
        """L_Stage1 and its terms; see :func:`stage1_loss`."""
        cfg = self.cfg
        w = read_window(batch, cfg, ("rgb", "tactile_left", "tactile_right"))
        v = self.visual_tokens(w["rgb"])  # (B, L, D)
        h = self.tactile_tokens(w["tactile_left"], w["tactile_right"])  # (B, L, D)
        cross = cross_modal_loss(v, h, cfg.temperature, gather)
        loss, logs = cfg.lambda_cross * cross, {"cross": cross.item()}
        if cfg.temporal_contrast:
            temp = temporal_contrast_loss(state(v, h), cfg.temperature, gather)
            loss, logs["temp"] = loss + cfg.lambda_temp * temp, temp.item()
        if cfg.lambda_cons > 0:
            keep1, keep2 = masks if masks is not None else random_patch_masks(cfg, v.shape[0], generator, v.device)
            s1 = state(self.visual_tokens(w["rgb"], keep1), h)  # (B, L, D)
            s2 = state(self.visual_tokens(w["rgb"], keep2), h)  # (B, L, D)
            cons = mask_consistency_loss(s1, s2)
            loss, logs["cons"] = loss + cfg.lambda_cons * cons, cons.item()
        logs["loss"] = loss.item()
        return loss, logs

    @torch.no_grad()
    def encode_tokens(self, visual_tokens: torch.Tensor, tactile_tokens: torch.Tensor,
                      task_id: torch.Tensor) -> torch.Tensor:
        """(B, L, D) x 2 -> mean_i s_i (B, D). ``task_id`` is unused: Stage I has no task conditioning."""
        return state(self.embed.visual(visual_tokens), self.embed.tactile(tactile_tokens)).mean(dim=1)  # (B, D)

    @torch.no_grad()
    def encode(self, window) -> torch.Tensor:
        w = read_window(window, self.cfg, ("rgb", "tactile_left", "tactile_right", "task_id"))
        frames = [self.encode_frames(w["rgb"][:, i], w["tactile_left"][:, i], w["tactile_right"][:, i])
                  for i in range(self.cfg.window_length)]  # slot by slot, as in VTMuseEncoder.encode
        v, h = (torch.stack(tokens, dim=1) for tokens in zip(*frames))  # (B, L, D) each
        return self.encode_tokens(v, h, w["task_id"])  # (B, D)


def random_patch_masks(cfg: VTMuseConfig, batch_size: int, generator: torch.Generator | None = None,
                       device: torch.device | str = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
    """Two independent random visual masks: kept patch indices, each (B, L, n_keep) int64, sorted."""
    n = (cfg.image_size // cfg.patch_size) ** 2
    n_keep = max(1, round(n * (1 - cfg.consistency_mask_ratio)))
    masks = []
    for _ in range(2):
        scores = torch.rand(batch_size, cfg.window_length, n, generator=generator)  # (B, L, N)
        masks.append(scores.argsort(dim=-1)[..., :n_keep].sort(dim=-1).values.to(device))  # (B, L, n_keep)
    return masks[0], masks[1]


def stage1_loss(model, batch, *, gather: bool = False, masks: tuple[torch.Tensor, torch.Tensor] | None = None,
                generator: torch.Generator | None = None) -> tuple[torch.Tensor, dict[str, float]]:
    """L_Stage1 on a window batch -> (loss, logs). ``model``: a Stage1Model, or one wrapped in
    DistributedDataParallel (the loss is the model's forward, so DDP sees it). ``gather``: InfoNCE
    negatives from every rank. ``masks``: the two visual masks (:func:`random_patch_masks`), drawn with
    ``generator`` when None."""
    return model(batch, gather=gather, masks=masks, generator=generator)
