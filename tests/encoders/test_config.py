"""VTMuseConfig: paper defaults, presets (the one TOML loader), JSON round trip, refused keys and cross-field checks."""

import json
from dataclasses import dataclass
from pathlib import Path

import pytest

from encoders import VTMuseConfig, load_preset, preset_path

CONFIGS = Path(__file__).resolve().parents[2] / "recipes" / "configs"


def test_paper_constants_are_the_defaults():
    cfg = VTMuseConfig()
    assert (cfg.window_length, cfg.temperature, cfg.beta, cfg.latent_dim) == (5, 0.07, 1e-3, 512)
    assert cfg.trainable_blocks == 3
    assert cfg.lambda_cross == cfg.lambda_temp == cfg.lambda_cons == cfg.lambda_rgb == cfg.lambda_depth == 1.0
    assert cfg.pretrained_visual is None and cfg.pretrained_tactile is None
    assert cfg.depth_change_in_contact  # the measured departure (vtrl issue 11); False is the paper's L_depth


@pytest.mark.parametrize("name", ["encoder_cpu_quick", "encoder_paper"])
def test_presets_load(name):
    cfg = load_preset(VTMuseConfig, name)
    assert load_preset(VTMuseConfig, CONFIGS / f"{name}.toml") == cfg  # a name or a path
    assert cfg.latent_dim == 512 and cfg.window_length == 5
    if name == "encoder_paper":
        assert (cfg.vit_dim, cfg.vit_depth, cfg.patch_size, cfg.image_size) == (768, 12, 16, 224)


def test_preset_overrides_and_unknown_keys(tmp_path):
    assert load_preset(VTMuseConfig, "encoder_cpu_quick", window_length=3).window_length == 3
    bad = tmp_path / "bad.toml"
    bad.write_text("windw_length = 4\n")
    with pytest.raises(ValueError, match=r"bad.toml: unknown keys \['windw_length'\]; expected fields of VTMuseConfig"):
        load_preset(VTMuseConfig, bad)
    with pytest.raises(FileNotFoundError, match="recipes/configs"):
        load_preset(VTMuseConfig, tmp_path / "none.toml")


@dataclass
class Settings:
    steps: int = 10
    lr: float = 1e-3

    def __post_init__(self):
        if self.steps < 1:
            raise ValueError(f"steps must be >= 1, got {self.steps}")


def test_the_toml_loader_reads_any_dataclass_and_names_what_is_wrong(tmp_path):
    path = tmp_path / "train.toml"
    path.write_text("steps = 5\n")
    assert load_preset(Settings, path) == Settings(steps=5)
    assert load_preset(Settings, path, lr=0.5, steps=None) == Settings(steps=5, lr=0.5)  # None: the preset's value
    path.write_text("steps = 0\n")
    with pytest.raises(ValueError, match=r"train.toml: steps must be >= 1, got 0"):
        load_preset(Settings, path)
    path.write_text("steps = 5\nseed = 1\n")
    with pytest.raises(ValueError, match=r"unknown keys \['seed'\]; expected fields of Settings, \['lr', 'steps'\]"):
        load_preset(Settings, path)
    with pytest.raises(FileNotFoundError, match=r"no preset 'encoder_cpu_quik' .* one of \[.*'encoder_cpu_quick'"):
        preset_path("encoder_cpu_quik")


def test_json_round_trip():
    cfg = VTMuseConfig(window_length=4, tactile_size=(16, 24), pretrained_visual="/x.safetensors")
    assert VTMuseConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg  # as checkpoints store it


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
