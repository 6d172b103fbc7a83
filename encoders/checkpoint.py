"""The checkpoint folder: one format for every model vtrl saves (the encoder's two stages, ACT, the residual
agent and policy, the SB3 baseline) and for the state a training run resumes from. Nothing is pickled.

    <folder>/config.json            {"format", "format_version", "kind", "config", "files"}: what the folder
                                    holds (kind), the JSON config that rebuilds it, the sha256 of every file
    <folder>/model.safetensors      the tensors; the header repeats kind and config, so that files of two
                                    saves (a hand-copied or edited file) are refused instead of loaded
    <folder>/optimizer.safetensors  optional: an optimiser's tensors, keys "state.<param>.<name>"
    <folder>/optimizer.json         optional: its param groups and non-tensor state (numbers, lists, None)
    <folder>/trainer.json           optional: a trainer's state (step, generator states, ...)
    <folder>/...                    what the caller writes beside (a run's run.json, a residual's base/)

``write_checkpoint`` publishes the folder atomically (``encoders.atomic.publish_folder``): a crash leaves
the old checkpoint or the new one. ``read_checkpoint`` checks the format, the kind, every file's hash and
the header's config. Around it, every loader runs the same two checks against what it builds:
``check_same_config`` and ``check_weights_fit``. A run folder (what a recipe writes) is accepted wherever
its checkpoint is: ``find_checkpoint`` looks inside.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file
from torch import nn

from encoders.atomic import file_sha256, publish_folder

FORMAT, FORMAT_VERSION = "vtrl-checkpoint", 3
#: The weights file's one metadata key: JSON (sorted keys) of the format, the kind and the config.
HEADER_KEY = "vtrl"
CONFIG_FILE, WEIGHTS_FILE, TRAINER_FILE = "config.json", "model.safetensors", "trainer.json"
OPTIMIZER_TENSORS, OPTIMIZER_META = "optimizer.safetensors", "optimizer.json"
#: Where a run folder keeps its checkpoint, in the order they are tried: the final policy of an RL or SB3
#: run, then the checkpoint of BC (the policy with its training state) or of pretraining (the encoder).
RUN_CHECKPOINTS = ("policy", "checkpoint")


@dataclass(frozen=True)
class Checkpoint:
    """A verified checkpoint folder, as ``read_checkpoint`` returns it."""

    path: Path
    kind: str
    config: dict[str, Any]
    """The JSON config that rebuilds the model (its layout is the kind's)."""
    tensors: dict[str, torch.Tensor]
    trainer: dict[str, Any] | None
    """The trainer state saved with it; None if it was saved without."""
    files: tuple[str, ...]
    """The files its hashes cover (every file in the folder when it was written, but config.json)."""


def write_checkpoint(folder: str | Path, kind: str, config: Mapping[str, Any], tensors: Mapping[str, torch.Tensor],
                     *, optimizer: torch.optim.Optimizer | None = None, trainer: Mapping[str, Any] | None = None,
                     beside: Sequence[Callable[[Path], object]] = ()) -> Path:
    """Publish a checkpoint at ``folder``, replacing any folder there; returns ``folder``.

    Args:
        kind: what the folder holds, e.g. "act" (``read_checkpoint`` refuses other kinds than it expects).
        config: JSON-ready; what rebuilds the model.
        tensors: the weights (a state dict), written as safetensors.
        optimizer: its state is saved, for ``load_optimizer``.
        trainer: JSON-ready trainer state (``Checkpoint.trainer``).
        beside: callables ``write(tmp)`` that add to the folder being written ``tmp`` what it holds beside
            the checkpoint (a ``run.json``, a residual policy's ``base/``), inside the same atomic publish.
    """
    folder = Path(folder)
    config_text = json.dumps(config, sort_keys=True)
    with publish_folder(folder) as tmp:
        # One header key: safetensors writes its metadata map in a per-process order, so several keys would
        # make the same weights a different file (and sha256) in each process.
        header = json.dumps({"format": FORMAT, "kind": kind, "config": json.loads(config_text)}, sort_keys=True)
        _save_tensors({name: t.detach().cpu().contiguous().clone() for name, t in tensors.items()}, tmp / WEIGHTS_FILE,
                      metadata={HEADER_KEY: header})
        if optimizer is not None:
            _save_optimizer(tmp, optimizer)
        if trainer is not None:
            (tmp / TRAINER_FILE).write_text(json.dumps(trainer))
        for write in beside:
            write(tmp)
        files = {p.name: file_sha256(p) for p in sorted(tmp.iterdir()) if p.is_file()}
        document = {"format": FORMAT, "format_version": FORMAT_VERSION, "kind": kind, "config": json.loads(config_text),
                    "files": files}
        (tmp / CONFIG_FILE).write_text(json.dumps(document, indent=2) + "\n")
    return folder


def read_checkpoint(folder: str | Path, kind: str | Collection[str]) -> Checkpoint:
    """The checkpoint at ``folder`` (or inside the run folder ``folder``: ``find_checkpoint``), verified: of
    the ``kind`` (or one of the kinds) expected, every file whole, the weights' header of the same save as
    config.json. Each refusal names what was expected, what was found and what to do."""
    kinds = _kinds(kind)
    folder = find_checkpoint(folder, kinds)
    config_file, weights_file = folder / CONFIG_FILE, folder / WEIGHTS_FILE
    document = _read_document(config_file)
    if document["kind"] not in kinds:
        raise ValueError(f"{folder} holds a {document['kind']!r} checkpoint, expected {_either(kinds)}: pass a "
                         f"checkpoint of that kind, or the run folder that holds one")
    for name, digest in document["files"].items():
        file = folder / name
        if not file.is_file():
            raise FileNotFoundError(f"checkpoint {folder} lacks {name}, listed in {CONFIG_FILE}: the folder is "
                                    f"incomplete; use another checkpoint or save again")
        found = file_sha256(file)
        if found != digest:
            raise ValueError(f"checkpoint file {file} is corrupted or truncated: sha256 expected {digest[:16]}..., "
                             f"found {found[:16]}...; use another checkpoint or save again")
    try:
        with safe_open(str(weights_file), framework="pt") as f:
            metadata = f.metadata() or {}
            tensors = {name: f.get_tensor(name) for name in f.keys()}
        header = json.loads(metadata[HEADER_KEY]) if HEADER_KEY in metadata else {}
    except (SafetensorError, OSError, ValueError) as err:
        raise ValueError(f"{weights_file} cannot be read as safetensors ({err}): the file is corrupted or "
                         f"truncated; use another checkpoint or save again") from None
    if header.get("format") != FORMAT or header.get("kind") != document["kind"] or "config" not in header:
        raise ValueError(f"{weights_file} has no {document['kind']!r} config in its header (found metadata "
                         f"{sorted(metadata)}): it was not written by write_checkpoint; save again")
    check_same_config(header["config"], document["config"],
                      f"{config_file} and {weights_file} come from different saves (the weights' header is expected)",
                      "Restore the matching config.json, or save again")
    trainer = json.loads((folder / TRAINER_FILE).read_text()) if TRAINER_FILE in document["files"] else None
    return Checkpoint(folder, document["kind"], document["config"], tensors, trainer, tuple(document["files"]))


def find_checkpoint(path: str | Path, kind: str | Collection[str]) -> Path:
    """``path`` if it is a checkpoint folder; else the checkpoint of ``kind`` (or one of the kinds) that the
    run folder ``path`` holds in ``policy/`` or ``checkpoint/`` (``RUN_CHECKPOINTS``), said on stdout."""
    kinds, path = _kinds(kind), Path(path)
    if (path / CONFIG_FILE).is_file():
        return path
    found = []
    for name in RUN_CHECKPOINTS:
        inside = path / name
        if (inside / CONFIG_FILE).is_file():
            try:
                inner = json.loads((inside / CONFIG_FILE).read_text()).get("kind")
            except (ValueError, AttributeError):
                inner = None
            if inner in kinds:
                print(f"{path} is a run folder: using its checkpoint {inside} ({inner})")
                return inside
            found.append(f"{name}/ holding a {inner!r} checkpoint")
    places = " or ".join(f"{name}/" for name in RUN_CHECKPOINTS)
    what = ("it does not exist" if not path.exists() else "; ".join(found) if found
            else f"it holds neither {CONFIG_FILE} nor {places}")
    raise FileNotFoundError(f"{path} is not a checkpoint of {_either(kinds)}: {what}. Expected a checkpoint folder "
                            f"({CONFIG_FILE} + {WEIGHTS_FILE}) or the run folder a recipe wrote (its --out), which "
                            f"holds one in {places}: pass one of those")


def load_optimizer(checkpoint: Checkpoint, optimizer: torch.optim.Optimizer) -> None:
    """Restore into ``optimizer`` the state saved with ``checkpoint``."""
    if OPTIMIZER_TENSORS not in checkpoint.files:
        raise FileNotFoundError(f"checkpoint {checkpoint.path} has no optimiser state: it was saved without one; "
                                f"resume from the checkpoint a training run wrote")
    meta = json.loads((checkpoint.path / OPTIMIZER_META).read_text())
    state = {int(param): dict(values) for param, values in meta["state"].items()}
    for key, value in load_file(str(checkpoint.path / OPTIMIZER_TENSORS)).items():
        _, param, name = key.split(".", 2)
        state[int(param)][name] = value
    try:
        optimizer.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
    except ValueError as e:
        raise ValueError(f"optimiser state in {checkpoint.path} does not fit this optimiser ({e}); build the "
                         f"optimiser over the same trainable parameters, in the same order, as the run that saved "
                         f"it") from None


def check_same_config(expected: Mapping[str, Any], found: Mapping[str, Any], source: str, fix: str,
                      fields: Sequence[str] | None = None) -> None:
    """Raise naming every field (of ``fields``, default all) whose values differ, as {field: (expected,
    found)}; the values are compared in their JSON form. ``source`` says what differs, ``fix`` what to do."""
    expected, found = json.loads(json.dumps(dict(expected))), json.loads(json.dumps(dict(found)))
    missing = "<missing>"
    names = fields if fields is not None else sorted(set(expected) | set(found))
    diff = {k: (expected.get(k, missing), found.get(k, missing)) for k in names
            if expected.get(k, missing) != found.get(k, missing)}
    if diff:
        raise ValueError(f"{source}; fields that differ {{field: (expected, found)}}: {diff}. {fix}")


def check_weights_fit(expected: Mapping[str, torch.Tensor], found: Mapping[str, torch.Tensor], source: str,
                      what: str, fix: str = "The weights and the config come from different models: use a "
                                            "matching pair, or save again") -> None:
    """Raise unless ``found`` has exactly the names and shapes of ``expected`` (the state dict of ``what``,
    the model the config builds), listing the missing, unexpected and misshapen tensors of ``source``."""
    own = {name: tuple(t.shape) for name, t in expected.items()}
    got = {name: tuple(t.shape) for name, t in found.items()}
    if own == got:
        return
    missing, unexpected = sorted(set(own) - set(got)), sorted(set(got) - set(own))
    shapes = {n: (own[n], got[n]) for n in sorted(set(own) & set(got)) if own[n] != got[n]}
    raise ValueError(f"{source}: the weights do not fit {what}; missing {_first(missing)}, unexpected "
                     f"{_first(unexpected)}, shapes (expected, found) {_first(shapes)}. {fix}")


def load_weights(module: nn.Module, tensors: Mapping[str, torch.Tensor], source: str) -> nn.Module:
    """``module`` with ``tensors`` loaded, after ``check_weights_fit`` against its own state dict."""
    check_weights_fit(module.state_dict(), tensors, source, f"the {type(module).__name__} its config describes")
    module.load_state_dict(tensors)
    return module


def _save_optimizer(folder: Path, optimizer: torch.optim.Optimizer) -> None:
    """Tensors to safetensors, the rest (param groups, numbers) to JSON: nothing pickled."""
    state = optimizer.state_dict()
    tensors, other = {}, {}
    for param, values in state["state"].items():
        other[str(param)] = {}
        for name, value in values.items():
            if isinstance(value, torch.Tensor):
                tensors[f"state.{param}.{name}"] = value.detach().cpu().contiguous().clone()
            else:
                other[str(param)][name] = value
    try:
        meta = json.dumps({"param_groups": state["param_groups"], "state": other}, indent=1)
    except TypeError as e:
        raise TypeError(f"optimizer state holds a value JSON cannot store ({e}); use an optimizer whose "
                        f"non-tensor state is numbers, strings, lists or None (Adam, AdamW, SGD)") from None
    _save_tensors(tensors, folder / OPTIMIZER_TENSORS)
    (folder / OPTIMIZER_META).write_text(meta)


def _save_tensors(tensors: Mapping[str, torch.Tensor], path: Path, metadata: dict[str, str] | None = None) -> None:
    """safetensors' ``save_file``, its I/O failures raised as the ``OSError`` they are (safetensors reports a full
    disk as a ``SafetensorError`` "... (os error 28)"), for ``publish_folder`` to name the path and the fix."""
    try:
        save_file(tensors, str(path), metadata=metadata)
    except SafetensorError as err:
        code = re.search(r"os error (\d+)", str(err))
        if code is None:
            raise
        raise OSError(int(code.group(1)), str(err), str(path)) from None


def _read_document(config_file: Path) -> dict[str, Any]:
    try:
        document = json.loads(config_file.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{config_file} is corrupted (not valid JSON: {err}); use another checkpoint or save "
                         f"again") from None
    if not isinstance(document, dict):
        raise ValueError(f"{config_file}: expected a JSON object, found {type(document).__name__}; use another "
                         f"checkpoint or save again")
    found = (document.get("format"), document.get("format_version"))
    if found != (FORMAT, FORMAT_VERSION):
        raise ValueError(f"{config_file}: expected a checkpoint of format {FORMAT!r} version {FORMAT_VERSION}, found "
                         f"format {found[0]!r} version {found[1]!r}. Checkpoints of the earlier formats "
                         f"('vtmuse-checkpoint' 1, policy format_version 1, format_version 2 with its metadata in three keys) are not converted: rerun the recipe "
                         f"that wrote it, into a fresh --out")
    lacking = sorted({"kind", "config", "files"} - set(document))
    if lacking:
        raise ValueError(f"{config_file} lacks {lacking}: it was not written by write_checkpoint; save again")
    return document


def _kinds(kind: str | Collection[str]) -> tuple[str, ...]:
    return (kind,) if isinstance(kind, str) else tuple(kind)


def _either(kinds: Sequence[str]) -> str:
    return " or ".join(repr(k) for k in kinds)


def _first(items: list | dict) -> list | dict | str:
    """The first five of ``items``, saying how many more there are."""
    if len(items) <= 5:
        return items
    head = dict(list(items.items())[:5]) if isinstance(items, dict) else items[:5]
    return f"{head} and {len(items) - 5} more"
