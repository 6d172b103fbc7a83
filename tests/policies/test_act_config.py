"""ACTConfig: cross-field rules, serialisation, presets."""

from pathlib import Path

import pytest

from encoders import load_preset
from vtrl.policies import ACTConfig, ACTPolicy

ROOT = Path(__file__).resolve().parents[2]
PRESETS = sorted((ROOT / "recipes" / "configs").glob("act_*.toml"))


def test_defaults_follow_act():
    config = ACTConfig()
    assert (config.latent_dim, config.kl_weight, config.d_model, config.n_heads) == (32, 10.0, 512, 8)
    assert (config.dim_feedforward, config.n_encoder_layers, config.n_decoder_layers) == (3200, 4, 1)
    assert (config.dropout, config.optimizer_lr, config.optimizer_weight_decay) == (0.1, 1e-5, 1e-4)
    assert config.temporal_ensemble_coeff == 0.01
    assert config.chunk_size == 20  # departure from ACT's 100, documented in the field


def test_observation_keys_per_variant():
    assert ACTConfig(variant="act-vision").observation_keys == ("rgb", "proprio")
    assert ACTConfig(variant="act-visuotactile").observation_keys == ("rgb", "tactile_left", "tactile_right", "proprio")
    assert ACTConfig(variant="act-vt-muse").observation_keys == (
        "rgb",
        "tactile_left",
        "tactile_right",
        "proprio",
        "vt_feature",
    )


@pytest.mark.parametrize(
    "overrides, words",
    [
        ({"variant": "act-diffusion"}, ["act-vision", "act-diffusion"]),
        ({"chunk_size": 10, "n_action_steps": 20}, ["20", "10"]),
        ({"temporal_ensembling": True, "n_action_steps": 5}, ["n_action_steps = 1", "5"]),
        ({"d_model": 100, "n_heads": 8}, ["100", "8"]),
        ({"cross_attention_after_layers": (1, 4)}, ["1 .. 3", "(1, 4)"]),
        ({"cross_attention_after_layers": (0,)}, ["1 .. 3", "(0,)"]),
        ({"backbone_channels": (12, 16), "backbone_groups": 8}, ["(12, 16)", "8"]),
    ],
)
def test_conflicts_name_both_values(overrides, words):
    with pytest.raises(ValueError) as err:
        ACTConfig(**overrides)
    for word in words:
        assert word in str(err.value)


def test_dict_round_trip_and_unknown_keys():
    config = ACTConfig(variant="act-vision", chunk_size=8, n_action_steps=4, backbone_channels=[8, 16])
    assert config.backbone_channels == (8, 16)
    assert ACTConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ValueError, match="chunk_sise"):
        ACTConfig.from_dict({"chunk_sise": 10})


@pytest.mark.parametrize("path", PRESETS, ids=lambda p: p.name)
def test_presets_load_for_every_variant(path, variant):
    config = load_preset(ACTConfig, path, variant=variant)
    assert config.variant == variant
    assert ACTConfig.from_dict(config.to_dict()) == config


def test_presets_exist():
    assert {p.name for p in PRESETS} >= {"act_cpu_quick.toml", "act_paper.toml"}


def test_paper_preset_is_act_sized():
    config = load_preset(ACTConfig, "act_paper")
    assert (config.chunk_size, config.d_model, config.dim_feedforward, config.n_heads) == (100, 512, 3200, 8)


def test_cpu_preset_parameter_count():
    counts = {}
    for variant in ("act-vision", "act-visuotactile", "act-vt-muse"):
        policy = ACTPolicy(load_preset(ACTConfig, "act_cpu_quick", variant=variant))
        counts[variant] = sum(p.numel() for p in policy.parameters())
    assert counts["act-vision"] < counts["act-visuotactile"] < counts["act-vt-muse"] < 5_000_000


def test_bad_preset_names_the_file(tmp_path):
    bad = tmp_path / "act_bad.toml"
    bad.write_text("chunk_size = 10\nn_action_steps = 50\n")
    with pytest.raises(ValueError, match="act_bad.toml"):
        load_preset(ACTConfig, bad)
