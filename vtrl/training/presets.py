"""Training presets: flat TOML tables under ``recipes/configs/`` read into typed dataclasses."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parents[2] / "recipes" / "configs"


def preset_path(name_or_path: str) -> Path:
    """``"pretrain_cpu_quick"`` -> ``recipes/configs/pretrain_cpu_quick.toml``; a path is taken as is."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = CONFIG_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in CONFIG_DIR.glob("*.toml"))
        raise FileNotFoundError(f"no preset {name_or_path!r} (looked for {path}); presets here: {known}")
    return path


def load_preset(cls, name_or_path: str, base: dict | None = None, **overrides):
    """A ``cls`` dataclass from a preset file over ``base`` (values the preset may replace), with
    ``overrides`` (None values ignored) on top."""
    path = preset_path(name_or_path)
    values = tomllib.loads(path.read_text())
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - fields)
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown}; {cls.__name__} has {sorted(fields)}")
    values = {**(base or {}), **values, **{k: v for k, v in overrides.items() if v is not None}}
    return cls(**values)
