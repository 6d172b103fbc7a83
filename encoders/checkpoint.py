"""Checkpoint folders, with nothing pickled:

    <folder>/config.json            format version, stage (1 or 2), the VTMuseConfig, sha256 of every
                                    data file, and the caller's ``extra`` JSON (e.g. the step)
    <folder>/model.safetensors      the model's state dict
    <folder>/optimizer.safetensors  optional: the optimiser's tensor state, keys "state.<param>.<name>"
    <folder>/optimizer.json         optional: its param groups and non-tensor state

A folder is written beside its final path and renamed into place, so a crash leaves either the old
checkpoint or the new one. Reading checks every file's hash, then (in :func:`load_state`) every key
and shape against the model that the stored config builds.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from torch import nn

from encoders.config import VTMuseConfig
from encoders.folders import replace_folder
from encoders.optimizer_state import OPTIMIZER_TENSORS, load_optimizer_state, save_optimizer_state

FORMAT = "vtmuse-checkpoint"
VERSION = 1
CONFIG_FILE, MODEL_FILE = "config.json", "model.safetensors"


@dataclass
class Checkpoint:
    path: Path
    stage: int
    config: VTMuseConfig
    state_dict: dict[str, torch.Tensor]
    extra: dict


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def save_checkpoint(path: str | Path, model: nn.Module, config: VTMuseConfig, stage: int,
                    optimizer: torch.optim.Optimizer | None = None, extra: dict | None = None) -> Path:
    """Writes ``model`` (and ``optimizer``) atomically to the folder ``path``, replacing any folder there."""
    if stage not in (1, 2):
        raise ValueError(f"stage must be 1 or 2, got {stage}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    save_file({k: v.detach().cpu().contiguous().clone() for k, v in model.state_dict().items()}, str(tmp / MODEL_FILE))
    if optimizer is not None:
        try:
            save_optimizer_state(tmp, optimizer)
        except TypeError:
            shutil.rmtree(tmp)
            raise
    files = {p.name: _sha256(p) for p in sorted(tmp.iterdir())}
    meta = {"format": FORMAT, "version": VERSION, "stage": stage, "config": config.to_dict(), "files": files,
            "extra": extra or {}}
    (tmp / CONFIG_FILE).write_text(json.dumps(meta, indent=2))
    return replace_folder(tmp, path)


def _read_meta(path: Path) -> dict:
    if not path.is_dir():
        raise FileNotFoundError(f"no checkpoint folder at {path}; expected a folder with {CONFIG_FILE} and "
                                f"{MODEL_FILE}")
    config_file = path / CONFIG_FILE
    if not config_file.is_file():
        raise FileNotFoundError(f"{path} is not a checkpoint: {CONFIG_FILE} is missing (an interrupted copy?); "
                                f"use another checkpoint or retrain")
    try:
        meta = json.loads(config_file.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{config_file} is corrupted (not JSON: {e}); use another checkpoint or retrain") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or meta.get("version") != VERSION:
        found = (meta.get("format"), meta.get("version")) if isinstance(meta, dict) else type(meta).__name__
        raise ValueError(f"{config_file}: expected format {FORMAT!r} version {VERSION}, found {found}")
    for name, digest in meta["files"].items():
        file = path / name
        if not file.is_file():
            raise FileNotFoundError(f"checkpoint {path} lacks {name}, listed in {CONFIG_FILE}; the folder is "
                                    f"incomplete: use another checkpoint or retrain")
        found = _sha256(file)
        if found != digest:
            raise ValueError(f"checkpoint file {file} is corrupted: sha256 expected {digest[:16]}..., found "
                             f"{found[:16]}...; use another checkpoint or retrain")
    return meta


def read_checkpoint(path: str | Path, stage: int | None = None) -> Checkpoint:
    """Reads and verifies a checkpoint folder. ``stage``: refuse a checkpoint of the other stage."""
    path = Path(path)
    meta = _read_meta(path)
    if stage is not None and meta["stage"] != stage:
        raise ValueError(f"{path} is a Stage {meta['stage']} checkpoint, expected Stage {stage}")
    try:
        config = VTMuseConfig.from_dict(meta["config"])
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path / CONFIG_FILE}: the stored config is invalid: {e}") from None
    try:
        state = load_file(str(path / MODEL_FILE))
    except SafetensorError as e:
        raise ValueError(f"{path / MODEL_FILE} is not a valid safetensors file ({e}); retrain or use another") from None
    return Checkpoint(path, meta["stage"], config, state, meta["extra"])


def load_state(model: nn.Module, state: dict[str, torch.Tensor], source: str) -> None:
    """Loads ``state`` into ``model`` after checking keys and shapes; a mismatch names what differs."""
    expected = model.state_dict()
    missing, unknown = sorted(set(expected) - set(state)), sorted(set(state) - set(expected))
    wrong = [f"{k}: expected {tuple(expected[k].shape)}, found {tuple(state[k].shape)}"
             for k in sorted(set(expected) & set(state)) if expected[k].shape != state[k].shape]
    if missing or unknown or wrong:
        def first(items):
            return f"{items[:5]}{f' and {len(items) - 5} more' if len(items) > 5 else ''}"
        raise ValueError(f"{source} does not fit the {type(model).__name__} built from its config: missing keys "
                         f"{first(missing)}, unexpected keys {first(unknown)}, shape mismatches {first(wrong)}. "
                         f"The weights and config.json come from different models: use a matching pair")
    model.load_state_dict(state)


def load_optimizer(path: str | Path, optimizer: torch.optim.Optimizer) -> None:
    """Restores an optimiser state written by :func:`save_checkpoint` (the hashes are checked first)."""
    path = Path(path)
    meta = _read_meta(path)
    if OPTIMIZER_TENSORS not in meta["files"]:
        raise FileNotFoundError(f"checkpoint {path} has no optimiser state; it was saved without one")
    load_optimizer_state(path, optimizer)
