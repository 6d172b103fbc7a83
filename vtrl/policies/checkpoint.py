"""A policy checkpoint is a folder: ``config.json`` + ``model.safetensors``. No pickle anywhere.

Both files are written atomically (temporary file, fsync, ``os.replace``), weights first. The
safetensors header carries a copy of the config, so a folder whose two files come from different
saves (an interrupted overwrite, a hand-copied file) is detected on load instead of loaded.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open, save_file

CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"
FORMAT_VERSION = 1


def _atomic_write(path: Path, write) -> None:
    """``write(temporary_path)``, then move it onto ``path`` in one step."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_checkpoint(folder: str | Path, kind: str, config: dict[str, Any], tensors: dict[str, torch.Tensor]) -> Path:
    """Write ``config`` (JSON-ready) and ``tensors`` under ``folder`` (created if needed)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    document = {"kind": kind, "format_version": FORMAT_VERSION, "config": config}
    text = json.dumps(document, indent=2, sort_keys=True) + "\n"
    metadata = {"kind": kind, "format_version": str(FORMAT_VERSION), "config": json.dumps(config, sort_keys=True)}
    contiguous = {name: t.detach().contiguous().cpu() for name, t in tensors.items()}
    _atomic_write(folder / WEIGHTS_FILE, lambda tmp: save_file(contiguous, tmp, metadata=metadata))
    _atomic_write(folder / CONFIG_FILE, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    return folder


def read_checkpoint(folder: str | Path, kind: str) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """(config, tensors) from a folder written by ``write_checkpoint``; raises with the cause and the fix."""
    folder = Path(folder)
    config_path, weights_path = folder / CONFIG_FILE, folder / WEIGHTS_FILE
    for path in (config_path, weights_path):
        if not path.is_file():
            raise FileNotFoundError(
                f"{path} not found: a {kind} checkpoint is a folder holding {CONFIG_FILE} and {WEIGHTS_FILE}, "
                "as written by save_pretrained"
            )
    try:
        document = json.loads(config_path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(
            f"{config_path} is not valid JSON ({err}); the file is corrupted: save the policy again"
        ) from err
    if not isinstance(document, dict) or not {"kind", "format_version", "config"} <= set(document):
        raise ValueError(
            f"{config_path} must hold the keys 'kind', 'format_version' and 'config', found "
            f"{sorted(document) if isinstance(document, dict) else type(document).__name__}; save the policy again"
        )
    if document["kind"] != kind:
        raise ValueError(f"{folder} holds a {document['kind']!r} checkpoint, expected {kind!r}")
    if document["format_version"] != FORMAT_VERSION:
        raise ValueError(
            f"{config_path} has format_version {document['format_version']}, this code reads {FORMAT_VERSION}"
        )
    try:
        with safe_open(str(weights_path), framework="pt") as f:
            metadata = f.metadata() or {}
        tensors = load_file(str(weights_path))
    except (SafetensorError, OSError, ValueError) as err:
        raise ValueError(
            f"{weights_path} cannot be read as safetensors ({err}); the file is corrupted or truncated: "
            "save the policy again"
        ) from err
    stored = metadata.get("config")
    if stored is None or metadata.get("kind") != kind:
        raise ValueError(f"{weights_path} has no {kind} config in its header; it was not written by save_pretrained")
    if json.loads(stored) != document["config"]:
        differences = config_differences(json.loads(stored), document["config"])
        raise ValueError(
            f"{config_path} and {weights_path} come from different saves; fields that differ "
            f"(weights' header vs config.json): {differences}. Restore the matching config.json or save again"
        )
    return document["config"], tensors


def config_differences(expected: dict[str, Any], found: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    """Fields whose values differ, as {field: (expected, found)}."""
    missing = "<missing>"
    keys = sorted(set(expected) | set(found))
    return {
        k: (expected.get(k, missing), found.get(k, missing))
        for k in keys
        if expected.get(k, missing) != found.get(k, missing)
    }


def check_weights_fit(own: dict[str, torch.Tensor], found: dict[str, torch.Tensor], source: str, what: str) -> None:
    """Raise unless ``found`` has exactly the names and shapes of ``own`` (a model's state dict); the error
    lists the missing, unexpected and misshapen tensors of ``source`` against the ``what`` it should fit."""
    own_shapes = {name: tuple(t.shape) for name, t in own.items()}
    found_shapes = {name: tuple(t.shape) for name, t in found.items()}
    if own_shapes == found_shapes:
        return
    missing = sorted(set(own_shapes) - set(found_shapes))
    unexpected = sorted(set(found_shapes) - set(own_shapes))
    shapes = {n: (own_shapes[n], found_shapes[n]) for n in sorted(set(own_shapes) & set(found_shapes))
              if own_shapes[n] != found_shapes[n]}
    raise ValueError(f"{source}: the weights do not fit {what}; missing {missing}, unexpected {unexpected}, shapes "
                     f"(expected, found) {shapes}. The files are inconsistent: save again")

