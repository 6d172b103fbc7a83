"""`VTMuseConfig`: every setting of the VT-MUSE encoder, its losses and its ablations, in one dataclass.

Presets are data, not code: TOML files under ``recipes/configs/`` (``encoder_cpu_quick.toml``,
``encoder_paper.toml``) read by ``encoders.presets.load_preset(VTMuseConfig, name)``. A preset names only
the fields it changes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass


@dataclass(frozen=True)
class VTMuseConfig:
    """Settings of the two-stage VT-MUSE encoder. The defaults are a small CPU model with the paper's losses."""

    # --- the observation window -------------------------------------------------------------------
    window_length: int = 5
    """L, slots per window (paper: 5; its window ablation tries 3, 4, 5, 6)."""
    stride: int = 2
    """s, control steps between slots. The paper keeps s fixed but does not give it; 2 at 20 Hz spans 0.4 s."""
    num_masked: int = 2
    """K, most recent slots whose visual tokens are masked in Stage II (paper: "the final K", value not
    given; its figure masks the last slot). 2 keeps a multi-frame RGB tail to reconstruct. 1 <= K <= L-1."""

    # --- inputs -------------------------------------------------------------------------------------
    image_size: int = 64
    """Side (px) of the square ``rgb`` frames; the visual ViT's input and the RGB decoder's output."""
    tactile_size: tuple[int, int] = (48, 36)
    """(rows, cols) of each tactile image and depth map; the depth decoder's output size."""
    tactile_image_size: int = 32
    """Side (px) of the tactile ViT's input: left and right images side by side, (rows, 2 cols), resized to it."""
    num_tasks: int = 4
    """Task identities c with a learnable task token (UniVTAC's four: LiftBottle, PullOutKey, InsertHole,
    InsertHDMI). Stage I pretraining raises it to its dataset's task count (``recipes/pretrain.py``)."""

    # --- the two ViTs (same shape, separate parameters) ---------------------------------------------
    patch_size: int = 8
    """ViT patch side (px). Paper-scale: 16 (ViT-B/16)."""
    vit_dim: int = 128
    """ViT width. Paper-scale: 768. Departure: a small ViT so that both stages train on 2 CPU cores."""
    vit_depth: int = 4
    """ViT blocks. Paper-scale: 12."""
    vit_heads: int = 4
    """ViT attention heads. Paper-scale: 12."""
    mlp_ratio: float = 4.0
    """Hidden width of every Transformer MLP, as a multiple of its width."""
    vit_pool: str = "cls"
    """Per-frame token: "cls" (the class token) or "mean" (mean of the patch tokens)."""
    pretrained_visual: str | None = None
    """Local safetensors file (timm/DeiT layout) that initialises the visual ViT. Departure: None, random
    initialisation, because no weights can be downloaded here; the paper starts from pretrained ViTs."""
    pretrained_tactile: str | None = None
    """The same for the tactile ViT. None: random initialisation (the paper: pretrained)."""
    trainable_blocks: int = 3
    """With a pretrained ViT, only its last N blocks (and final norm) train in Stage I (paper: 3).
    A randomly initialised ViT trains entirely: there is no pretrained knowledge to keep."""

    # --- tokens, memory and latent ------------------------------------------------------------------
    token_dim: int = 128
    """D, width of the per-frame tokens, the temporal memory and the latent Transformers. Paper: not given."""
    num_heads: int = 4
    """Attention heads of the task query, the memory, the readout and the latent Transformers."""
    memory_depth: int = 2
    """Blocks of the temporal memory Transformer. Paper: not given."""
    latent_depth: int = 2
    """Blocks of each latent Transformer (prior and posterior). Paper: not given."""
    latent_dim: int = 512
    """Size of z; the deployed feature is mu_p (paper: 512)."""
    decoder_channels: int = 32
    """Channels of the convolutional RGB and depth decoders. Paper: not given."""

    # --- Stage I --------------------------------------------------------------------------------------
    temperature: float = 0.07
    """tau of every InfoNCE (paper: 0.07)."""
    lambda_cross: float = 1.0
    """Weight of the symmetric visual-tactile InfoNCE (paper: 1)."""
    lambda_temp: float = 1.0
    """Weight of the adjacent-slot temporal-state contrast (paper: 1)."""
    lambda_cons: float = 1.0
    """Weight of the mask-consistency loss (paper: 1)."""
    consistency_mask_ratio: float = 0.5
    """Share of each frame's visual patches hidden by each of the two random masks of the consistency
    loss. The paper does not say what a visual mask hides; here it drops random ViT patches per frame."""

    # --- Stage II -------------------------------------------------------------------------------------
    lambda_rgb: float = 1.0
    """lambda_I, weight of the masked-frame RGB reconstruction (paper: 1)."""
    lambda_depth: float = 1.0
    """lambda_D, weight of the tactile depth-change prediction (paper: 1)."""
    beta: float = 1e-3
    """Weight of KL(q || p) (paper: 1e-3)."""
    depth_change_in_contact: bool = True
    """True: L_depth sums only over the pixels in contact (depth > 0) in both slots of each change, leaving
    out contact made or lost between them; False: every pixel (the paper). Departure (vtrl issue 11,
    LiftBottle, quick preset): over every pixel, 98 % of the target's energy is contact made or lost in the
    masked slots (4235 mm^2 a window, against 32 while the grasped bottle turns), which the visible tactile
    slots show and which says nothing of the hidden centre of mass (ridge R^2 -0.08); the changes within the
    contact do (R^2 0.94), and the decoder trained on every pixel missed them (squared error 12 x their
    energy). In contact only, those windows hold 16 % of the energy and the target keeps its R^2 (0.54)."""

    token_whitening: float = 1e-6
    """eps of the fixed whitening through which Stage II reads the frozen Stage I tokens (``encoders.whitening``,
    fitted on pretraining windows when Stage II starts); 0: none, the paper. Departure (vtrl issue 11,
    LiftBottle, quick preset, 200 Stage II steps from one Stage I): Stage I's contrastive losses leave the tokens
    dimensionally collapsed (3 visual and 2 tactile directions of 128 above 1 % of the largest variance), and
    the hidden centre of mass lies in the small ones. Read as they are, Stage II fits the few large directions
    and mu_p loses it: counterfactual ridge R^2 (``recipes/probe``, 36 held-out episodes) 5-9 / 10-19 / 20+
    steps after contact, Stage I tokens 0.70 / 0.74 / 0.52, mu_p unwhitened 0.13 / 0.14 / 0.22, whitened with
    eps 1e-6 0.76 / 0.64 / 0.46 (seed 0) and 0.74 / 0.75 / 0.39 (seed 1), eps 1e-5 0.66 / 0.67 / 0.46.
    The bottle's mass, weakly carried by the tokens (0.28 / 0.22), falls from 0.36 / 0.28 to 0.09 / 0.08."""

    # --- ablations of the paper's tables ---------------------------------------------------------------
    temporal_contrast: bool = True
    """False: "w/o temporal contrast", Stage I without L_temp (the architecture is unchanged)."""
    rgb_reconstruction: bool = True
    """False: "w/o visual reconstruction", Stage II without the RGB decoder and L_rgb."""
    depth_prediction: bool = True
    """False: "w/o tactile depth prediction", Stage II without the depth decoder and L_depth."""
    stage1_only: bool = False
    """True: "Stage I only", no Stage II; the deployed feature is the mean of the Stage I states s_i."""

    def __post_init__(self):
        object.__setattr__(self, "tactile_size", tuple(int(v) for v in self.tactile_size))
        L, K = self.window_length, self.num_masked
        if L < 2:
            raise ValueError(f"window_length must be >= 2 (adjacent slots are contrasted), got {L}")
        if not 1 <= K <= L - 1:
            raise ValueError(
                f"num_masked must be in [1, window_length - 1] = [1, {L - 1}] (slot 0 has no depth change and "
                f"one visual slot must stay visible), got num_masked={K} with window_length={L}"
            )
        if self.stride < 1:
            raise ValueError(f"stride must be >= 1 control step, got {self.stride}")
        if len(self.tactile_size) != 2:
            raise ValueError(f"tactile_size must be (rows, cols), got {self.tactile_size}")
        for name, side in (("image_size", self.image_size), ("tactile_image_size", self.tactile_image_size)):
            if side % self.patch_size:
                raise ValueError(
                    f"{name}={side} must be a multiple of patch_size={self.patch_size}; change one of them"
                )
        for name, side in (("image_size", self.image_size), ("tactile_size", self.tactile_size)):
            if any(v < 8 for v in (side if isinstance(side, tuple) else (side,))):
                raise ValueError(f"{name}={side} must be at least 8 px (the decoders upsample 3 times by 2)")
        if self.vit_dim % self.vit_heads:
            raise ValueError(f"vit_dim={self.vit_dim} must be divisible by vit_heads={self.vit_heads}")
        if self.token_dim % self.num_heads:
            raise ValueError(f"token_dim={self.token_dim} must be divisible by num_heads={self.num_heads}")
        if not 0 <= self.trainable_blocks <= self.vit_depth:
            raise ValueError(
                f"trainable_blocks={self.trainable_blocks} must be in [0, vit_depth={self.vit_depth}]"
            )
        if self.vit_pool not in ("cls", "mean"):
            raise ValueError(f"vit_pool must be 'cls' or 'mean', got {self.vit_pool!r}")
        if not 0.0 <= self.consistency_mask_ratio < 1.0:
            raise ValueError(f"consistency_mask_ratio must be in [0, 1), got {self.consistency_mask_ratio}")
        if self.token_whitening < 0:
            raise ValueError(f"token_whitening must be >= 0 (0: no whitening, the paper), got {self.token_whitening}")
        if self.temperature <= 0 or self.beta < 0:
            raise ValueError(f"temperature must be > 0 and beta >= 0, got {self.temperature} and {self.beta}")
        for weight, switch in (("lambda_temp", "temporal_contrast"), ("lambda_rgb", "rgb_reconstruction"),
                               ("lambda_depth", "depth_prediction")):
            if getattr(self, switch) and getattr(self, weight) <= 0:
                raise ValueError(
                    f"{weight}={getattr(self, weight)} with {switch}=True: weights must be > 0; "
                    f"to ablate the term set {switch}=false"
                )
        for weight in ("lambda_cross", "lambda_cons"):
            if getattr(self, weight) < 0:
                raise ValueError(f"{weight} must be >= 0, got {getattr(self, weight)}")
        if not (self.rgb_reconstruction or self.depth_prediction or self.stage1_only):
            raise ValueError(
                "rgb_reconstruction=False and depth_prediction=False leave Stage II only its KL term; "
                "that is the 'Stage I only' ablation: set stage1_only=true instead"
            )

    @property
    def num_visible(self) -> int:
        """L - K, the slots whose visual tokens the prior sees."""
        return self.window_length - self.num_masked

    def to_dict(self) -> dict:
        """Plain JSON-ready dict of every field."""
        out = dataclasses.asdict(self)
        out["tactile_size"] = list(self.tactile_size)
        return out

    @classmethod
    def from_dict(cls, data: dict) -> VTMuseConfig:
        """Inverse of :meth:`to_dict`; every field must be present (a checkpoint's config is complete)."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown, missing = sorted(set(data) - names), sorted(names - set(data))
        if unknown or missing:
            raise ValueError(
                f"VTMuseConfig.from_dict: unknown keys {unknown}, missing keys {missing}; expected exactly "
                f"the fields of VTMuseConfig. The dict comes from another version of vtrl, or was edited: "
                f"rename or remove the unknown keys and add the missing ones"
            )
        return cls(**data)
