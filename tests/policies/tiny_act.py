"""Tiny ACT configs and synthetic observations shared by the policy tests (CPU, milliseconds)."""

from __future__ import annotations

import torch

from vtrl.policies import ACTConfig, ACTPolicy

CHUNK = 5


def tiny_config(variant: str = "act-vt-muse", **overrides) -> ACTConfig:
    values = {
        "variant": variant,
        "chunk_size": CHUNK,
        "n_action_steps": CHUNK,
        "d_model": 32,
        "n_heads": 2,
        "dim_feedforward": 64,
        "n_vae_encoder_layers": 1,
        "backbone_channels": (8, 16),
        "backbone_groups": 4,
        "n_memory_tokens": 2,
        "vt_feature_dim": 24,
    }
    values.update(overrides)
    return ACTConfig(**values)


def dataset_stats(config: ACTConfig) -> dict:
    """Random statistics for every key the policy standardises (``config.normalized_keys``)."""
    generator = torch.Generator().manual_seed(123)
    stats = {}
    for key, shape in config.normalized_keys.items():
        n = shape[0]
        scale = {"proprio": 1.0, "action": 0.1, "vt_feature": 1.0}.get(key, 0.2)  # images: [0, 1] units
        low = {"proprio": 0.5, "action": 0.2, "vt_feature": 0.5}.get(key, 0.1)
        stats[key] = {"mean": scale * torch.randn(n, generator=generator) + (0.5 if shape == (3, 1, 1) else 0.0),
                      "std": torch.rand(n, generator=generator) * (0.3 if shape == (3, 1, 1) else 1.0) + low}
    return stats


def tiny_policy(variant: str = "act-vt-muse", seed: int = 0, **overrides) -> ACTPolicy:
    torch.manual_seed(seed)
    config = tiny_config(variant, **overrides)
    return ACTPolicy(config, dataset_stats(config))


def observations(config: ACTConfig, batch: int | None = 2, seed: int = 0) -> dict[str, torch.Tensor]:
    """One (batch=None) or a batch of synthetic observations for ``config``'s variant."""
    g = torch.Generator().manual_seed(seed)
    lead = () if batch is None else (batch,)
    obs = {
        "rgb": torch.randint(0, 256, (*lead, 64, 64, 3), dtype=torch.uint8, generator=g),
        "tactile_left": torch.randint(0, 256, (*lead, 32, 32, 3), dtype=torch.uint8, generator=g),
        "tactile_right": torch.randint(0, 256, (*lead, 32, 32, 3), dtype=torch.uint8, generator=g),
        "proprio": torch.randn(*lead, config.proprio_dim, generator=g),
        "vt_feature": torch.randn(*lead, config.vt_feature_dim, generator=g),
    }
    return {k: obs[k] for k in config.observation_keys}


def training_batch(config: ACTConfig, batch: int = 4, n_pad: int = 2, seed: int = 0) -> dict[str, torch.Tensor]:
    """Observations + an action chunk whose last ``n_pad`` steps are padding (past the episode's end)."""
    g = torch.Generator().manual_seed(seed + 1)
    out = observations(config, batch, seed)
    out["action"] = torch.rand(batch, config.chunk_size, config.action_dim, generator=g) * 2 - 1
    is_pad = torch.zeros(batch, config.chunk_size, dtype=torch.bool)
    if n_pad:
        is_pad[:, -n_pad:] = True
    out["action_is_pad"] = is_pad
    return out
