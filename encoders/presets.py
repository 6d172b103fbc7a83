"""Presets: flat TOML tables under ``recipes/configs/`` read into typed dataclasses, the one TOML loader
(encoder, ACT, training and pipeline presets alike). It lives in the lowest layer that reads presets, so
that ``encoders`` and ``vtrl`` both use it."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parents[1] / "recipes" / "configs"


def preset_path(name_or_path: str | Path) -> Path:
    """``"pretrain_cpu_quick"`` -> ``recipes/configs/pretrain_cpu_quick.toml``; a ``.toml`` path is taken as is."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = CONFIG_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in CONFIG_DIR.glob("*.toml"))
        raise FileNotFoundError(f"no preset {str(name_or_path)!r} (looked for {path}): expected a preset name from "
                                f"{CONFIG_DIR}, one of {known}, or the path of a .toml file")
    return path


def load_preset(cls, name_or_path: str | Path, base: dict | None = None, **overrides):
    """A ``cls`` dataclass from the preset ``name_or_path`` (``preset_path``): its keys are fields of ``cls``
    (omitted fields keep ``base``'s values, else their defaults), then ``overrides`` on top (None values ignored). Unknown keys and
    values that ``cls`` refuses raise an error that names the file."""
    path = preset_path(name_or_path)
    with path.open("rb") as f:
        values = tomllib.load(f)
    fields = sorted(f.name for f in dataclasses.fields(cls))
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown}; expected fields of {cls.__name__}, {fields}: rename or "
                         f"remove them")
    values = {**(base or {}), **values, **{k: v for k, v in overrides.items() if v is not None}}
    try:
        return cls(**values)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: {err}") from err
