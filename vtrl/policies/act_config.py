"""Configuration of the Action Chunking Transformer (ACT) policy and its VT-MUSE variant.

Defaults follow ACT (Zhao et al. 2023, and LeRobot's ``configuration_act.py``) and the VT-MUSE paper
(``shared/paper/vt-muse.tex``, "Action Policy" and "Policy Training"); every departure sits next to
the default it changes, with the reason. Presets are data: ``recipes/configs/act_*.toml``, read by
``encoders.presets.load_preset(ACTConfig, name, variant=...)``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from envs import PROPRIO_DIM

VARIANTS = ("act-vision", "act-visuotactile", "act-vt-muse")
"""``act-vision``: current RGB + proprio. ``act-visuotactile``: + both tactile images.
``act-vt-muse`` (ours): + the frozen VT-MUSE memory ``vt_feature`` read through gated cross-attention."""


@dataclass(frozen=True)
class Execution:
    """How an action-chunking policy executes its chunks, chosen at evaluation: an execution choice, not a
    weight, so it applies to a trained checkpoint without retraining or rewriting it (``ACTPolicy.with_execution``).
    A field left None keeps the checkpoint's value."""

    n_action_steps: int | None = None
    """Actions taken from each predicted chunk before the next inference (``ACTConfig.n_action_steps``); 1
    re-plans at every step."""
    temporal_ensembling: bool | None = None
    """Predict a chunk at every step and average every prediction made for it (``ACTConfig.temporal_ensembling``);
    True needs n_action_steps 1, which it implies when ``n_action_steps`` is None."""

    def overrides(self) -> dict[str, Any] | None:
        """The fields this execution sets (None when it sets none: every checkpoint executes as saved)."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None} or None

    def apply(self, config: ACTConfig) -> ACTConfig:
        """``config`` executing this way; the error says which value is refused and what to pass instead."""
        ensembling = config.temporal_ensembling if self.temporal_ensembling is None else self.temporal_ensembling
        steps = self.n_action_steps
        if steps is None:
            steps = 1 if self.temporal_ensembling else config.n_action_steps
        if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= config.chunk_size:
            raise ValueError(f"n_action_steps: expected an integer in [1, chunk_size = {config.chunk_size}] (the "
                             f"policy predicts {config.chunk_size} actions per chunk), found {steps!r}")
        if ensembling and steps != 1:
            raise ValueError(f"temporal ensembling predicts a chunk at every step, so it needs n_action_steps = 1, "
                             f"found {steps}: pass n_action_steps 1 or leave it out, or drop temporal ensembling")
        return dataclasses.replace(config, n_action_steps=steps, temporal_ensembling=ensembling)


@dataclass
class ACTConfig:
    """Every field of the ACT policy; cross-field rules are checked in ``__post_init__``."""

    # --- Variant ---------------------------------------------------------------------------------
    variant: str = "act-vt-muse"
    """Which observations the policy reads; one of ``VARIANTS``."""

    # --- Inputs and outputs ----------------------------------------------------------------------
    proprio_dim: int = PROPRIO_DIM
    """Length of ``proprio`` (end-effector pose, finger opening, velocities)."""
    action_dim: int = 7
    """Length of ``action``: delta EE translation (3), delta rotation (3), gripper (1)."""
    vt_feature_dim: int = 512
    """Length of ``vt_feature``, the frozen VT-MUSE representation mu_p (the paper: 512). ``recipes.bc`` sets it to
    its encoder's feature size."""

    # --- Action chunking and execution -----------------------------------------------------------
    chunk_size: int = 20
    """K, actions predicted per inference. ACT and LeRobot: 100 (50 Hz ALOHA, 400-700-step episodes).
    Departure: our episodes are about 20-120 control steps at 20 Hz, so a 100-step chunk would be
    mostly padding; 20 steps (1 s) is the same horizon in seconds as ACT's 100 steps at 50 Hz / 2.
    The paper preset (``act_paper.toml``) restores 100."""
    n_action_steps: int = 20
    """Actions taken from each predicted chunk before the next inference (the action queue).
    LeRobot: ``n_action_steps = chunk_size`` (100). Must be 1 with temporal ensembling."""
    temporal_ensembling: bool = False
    """Predict a chunk at every step and average all chunks' predictions for the current step
    (original ACT's ``temporal_agg``). LeRobot: off by default, as here."""
    temporal_ensemble_coeff: float = 0.01
    """m in the ensembling weights w_i = exp(-m * i), i = 0 for the oldest prediction: with m > 0 the
    oldest prediction weighs most (ACT: 0.01)."""

    # --- Transformer ------------------------------------------------------------------------------
    d_model: int = 512
    """Width of every token (ACT: 512)."""
    n_heads: int = 8
    """Attention heads (ACT: 8)."""
    dim_feedforward: int = 3200
    """Hidden width of each feed-forward block (ACT: 3200)."""
    n_encoder_layers: int = 4
    """Layers of the observation encoder, the paper's "four-layer transformer policy backbone" (ACT: 4)."""
    n_decoder_layers: int = 1
    """Layers of the action decoder (ACT: 1; the original's 7 used only the first, ACT issue #25)."""
    dropout: float = 0.1
    """Dropout in every attention and feed-forward block (ACT: 0.1)."""
    feedforward_activation: str = "relu"
    """Activation of the feed-forward blocks, ``relu`` or ``gelu`` (ACT: relu)."""

    # --- CVAE (action-chunk encoder, training only) -----------------------------------------------
    use_vae: bool = True
    """Train with ACT's CVAE objective. Off: the latent token is zero and the KL term is 0."""
    latent_dim: int = 32
    """Size of the style variable z (ACT: 32). z = 0 at inference, as ACT does."""
    n_vae_encoder_layers: int = 4
    """Layers of the CVAE encoder over [CLS, proprio, action chunk] (ACT: 4)."""
    kl_weight: float = 10.0
    """lambda_act, the weight of the KL term in L1 + lambda_act * KL (ACT: 10; the paper does not give it)."""

    # --- Image backbones --------------------------------------------------------------------------
    backbone_channels: tuple[int, ...] = (64, 128, 256, 512)
    """Output channels of the stages of the small CNN that turns each image into tokens; each stage
    (a stride-2 and a stride-1 3x3 convolution) halves the resolution. Default: ResNet18's stage
    widths; four stages turn the 64x64 RGB image into 4x4 = 16 tokens and each 32x32 tactile image
    into 2x2, the two side by side 2x4 = 8 tokens (three stages: 8x8 and 4x8). Departure: ACT uses an
    ImageNet-pretrained ResNet18 (its layer4 map); torchvision and timm do not import in this
    environment, and on 64x64 images ResNet18's stride 32 leaves a 2x2 map. The RGB and tactile
    backbones are separate (same architecture, own weights); the two fingers share the tactile one."""
    backbone_groups: int = 8
    """Groups of the GroupNorm after each convolution. ACT's pretrained ResNet uses frozen BatchNorm;
    trained from scratch we follow Diffusion Policy (Chi et al. 2023), which replaces BatchNorm with
    GroupNorm: batch-independent, so train and eval agree and no running statistics drift."""

    # --- VT-MUSE memory (act-vt-muse only) --------------------------------------------------------
    n_memory_tokens: int = 4
    """Memory tokens U the adapter makes out of ``vt_feature``. The paper does not say how many; one
    token would make the cross-attention softmax constant (a single key), so we use 4."""
    cross_attention_after_layers: tuple[int, ...] = (1, 3)
    """Gated cross-attention X' = X + g * CrossAttn(X, U, U) is inserted after these encoder layers
    (1-based). The paper: "a four-layer transformer policy backbone with two intermediate cross
    attention layers"; it does not say where, so we spread them: after layers 1 and 3 of 4, each
    followed by at least one self-attention layer. Each must lie in 1 .. n_encoder_layers - 1."""
    gate_init: float = -3.0
    """gamma at initialisation; the gate is g = sigmoid(gamma), one learnable scalar per cross-attention
    layer. The paper: "initialized such that the auxiliary representation has only a small influence";
    sigmoid(-3) = 0.047, so the memory starts at about 5 % weight."""

    # --- Normalisation ----------------------------------------------------------------------------
    norm_std_min: float = 1e-3
    """Lower bound applied to the dataset standard deviations of every standardised key (a constant
    dimension, e.g. a gripper that never opens, would otherwise divide by zero)."""

    # --- Training ---------------------------------------------------------------------------------
    optimizer_lr: float = 1e-5
    """AdamW learning rate (ACT: 1e-5). The CPU preset raises it for a small model and a 10-minute budget."""
    optimizer_weight_decay: float = 1e-4
    """AdamW weight decay (ACT: 1e-4)."""

    def __post_init__(self) -> None:
        self.backbone_channels = tuple(self.backbone_channels)
        self.cross_attention_after_layers = tuple(self.cross_attention_after_layers)
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        if self.n_action_steps > self.chunk_size:
            raise ValueError(
                f"n_action_steps ({self.n_action_steps}) must be <= chunk_size ({self.chunk_size}): "
                "a chunk cannot supply more actions than it holds"
            )
        if self.n_action_steps < 1:
            raise ValueError(f"n_action_steps must be >= 1, got {self.n_action_steps}")
        if self.temporal_ensembling and self.n_action_steps != 1:
            raise ValueError(
                f"temporal_ensembling needs n_action_steps = 1 (a new chunk at every step), "
                f"got n_action_steps = {self.n_action_steps}"
            )
        if self.d_model % self.n_heads != 0:
            raise ValueError(f"d_model ({self.d_model}) must be divisible by n_heads ({self.n_heads})")
        if self.d_model % 4 != 0:
            raise ValueError(f"d_model ({self.d_model}) must be divisible by 4 (2D sinusoidal positions)")
        if self.feedforward_activation not in ("relu", "gelu"):
            raise ValueError(f"feedforward_activation must be 'relu' or 'gelu', got {self.feedforward_activation!r}")
        if not self.backbone_channels:
            raise ValueError("backbone_channels must name at least one stage")
        for channels in self.backbone_channels:
            if channels % self.backbone_groups != 0:
                raise ValueError(
                    f"every backbone_channels entry must be divisible by backbone_groups ({self.backbone_groups}), "
                    f"got {self.backbone_channels}"
                )
        if len(set(self.cross_attention_after_layers)) != len(self.cross_attention_after_layers):
            raise ValueError(f"cross_attention_after_layers has repeats: {self.cross_attention_after_layers}")
        for layer in self.cross_attention_after_layers:
            if not 1 <= layer <= self.n_encoder_layers - 1:
                raise ValueError(
                    f"cross_attention_after_layers entries must be intermediate encoder layers "
                    f"1 .. {self.n_encoder_layers - 1} (n_encoder_layers = {self.n_encoder_layers}), "
                    f"got {self.cross_attention_after_layers}"
                )
        if self.n_memory_tokens < 1:
            raise ValueError(f"n_memory_tokens must be >= 1, got {self.n_memory_tokens}")
        if self.temporal_ensemble_coeff < 0:
            raise ValueError(
                "temporal_ensemble_coeff must be >= 0 (the oldest prediction weighted most), "
                f"got {self.temporal_ensemble_coeff}"
            )

    # --- Derived values ---------------------------------------------------------------------------
    @property
    def uses_tactile(self) -> bool:
        return self.variant in ("act-visuotactile", "act-vt-muse")

    @property
    def uses_vt_memory(self) -> bool:
        return self.variant == "act-vt-muse"

    @property
    def observation_keys(self) -> tuple[str, ...]:
        """The observation keys the policy reads, in a fixed order."""
        tactile = ("tactile_left", "tactile_right") if self.uses_tactile else ()
        memory = ("vt_feature",) if self.uses_vt_memory else ()
        return ("rgb", *tactile, "proprio", *memory)

    @property
    def normalized_keys(self) -> dict[str, tuple[int, ...]]:
        """Every key the policy standardises with dataset statistics -> the statistics' shape: the
        observation keys (images per channel, (3, 1, 1) against (B, 3, H, W)), then ``action``."""
        shapes = {"proprio": (self.proprio_dim,), "vt_feature": (self.vt_feature_dim,), "action": (self.action_dim,)}
        return {key: shapes.get(key, (3, 1, 1)) for key in (*self.observation_keys, "action")}

    # --- Serialisation ----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of every field (tuples become lists)."""
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> ACTConfig:
        """Inverse of ``to_dict``; unknown keys raise (a typo must not silently fall back to a default)."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown ACTConfig fields {unknown}; known fields: {sorted(known)}")
        return cls(**values)
