"""VTMuseConfig: paper defaults, presets, JSON round trip, refused keys and cross-field checks."""

from pathlib import Path

import pytest

from encoders import VTMuseConfig, load_config

CONFIGS = Path(__file__).resolve().parents[2] / "recipes" / "configs"


def test_paper_constants_are_the_defaults():
    cfg = VTMuseConfig()
    assert (cfg.window_length, cfg.temperature, cfg.beta, cfg.latent_dim) == (5, 0.07, 1e-3, 512)
    assert cfg.trainable_blocks == 3
    assert cfg.lambda_cross == cfg.lambda_temp == cfg.lambda_cons == cfg.lambda_rgb == cfg.lambda_depth == 1.0
    assert cfg.pretrained_visual is None and cfg.pretrained_tactile is None


@pytest.mark.parametrize("name", ["encoder_cpu_quick", "encoder_paper"])
def test_presets_load(name):
    cfg = load_config(CONFIGS / f"{name}.toml")
    assert cfg.latent_dim == 512 and cfg.window_length == 5
    if name == "encoder_paper":
        assert (cfg.vit_dim, cfg.vit_depth, cfg.patch_size, cfg.image_size) == (768, 12, 16, 224)


def test_preset_overrides_and_unknown_keys(tmp_path):
    assert load_config(CONFIGS / "encoder_cpu_quick.toml", window_length=3).window_length == 3
    bad = tmp_path / "bad.toml"
    bad.write_text("windw_length = 4\n")
    with pytest.raises(ValueError, match="windw_length"):
        load_config(bad)
    with pytest.raises(FileNotFoundError, match="recipes/configs"):
        load_config(tmp_path / "none.toml")


def test_json_round_trip():
    cfg = VTMuseConfig(window_length=4, tactile_size=(16, 24), pretrained_visual="/x.safetensors")
    assert VTMuseConfig.from_json(cfg.to_json()) == cfg


def test_from_dict_names_unknown_and_missing_keys():
    data = VTMuseConfig().to_dict()
    del data["beta"]
    data["bogus"] = 1
    with pytest.raises(ValueError, match=r"unknown keys \['bogus'\], missing keys \['beta'\]"):
        VTMuseConfig.from_dict(data)


@pytest.mark.parametrize("kwargs, match", [
    (dict(window_length=3, num_masked=3), "num_masked=3 with window_length=3"),
    (dict(image_size=60), "image_size=60 must be a multiple of patch_size=8"),
    (dict(token_dim=130), "token_dim=130 must be divisible by num_heads=4"),
    (dict(trainable_blocks=5), r"trainable_blocks=5 must be in \[0, vit_depth=4\]"),
    (dict(lambda_temp=0.0), "set temporal_contrast=false"),
    (dict(rgb_reconstruction=False, depth_prediction=False), "stage1_only=true"),
    (dict(vit_pool="max"), "vit_pool"),
])
def test_cross_field_checks_name_both_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        VTMuseConfig(**kwargs)


@pytest.mark.parametrize("L", [3, 4, 5, 6])
def test_window_lengths_of_the_ablation(L):
    assert VTMuseConfig(window_length=L).num_visible == L - 2
