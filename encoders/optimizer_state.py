"""An optimiser's state as ``optimizer.safetensors`` (its tensors) + ``optimizer.json`` (the rest).

Nothing is pickled: tensors go to safetensors under keys ``state.<param>.<name>``; param groups and
non-tensor state (numbers, strings, lists, None) go to JSON. Shared by every checkpoint that resumes
training (encoders, policies).
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

OPTIMIZER_TENSORS, OPTIMIZER_META = "optimizer.safetensors", "optimizer.json"


def save_optimizer_state(folder: str | Path, optimizer: torch.optim.Optimizer) -> None:
    """Write ``optimizer``'s state into ``folder`` (which must exist)."""
    folder = Path(folder)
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
    save_file(tensors, str(folder / OPTIMIZER_TENSORS))
    (folder / OPTIMIZER_META).write_text(meta)


def load_optimizer_state(folder: str | Path, optimizer: torch.optim.Optimizer) -> None:
    """Restore into ``optimizer`` the state :func:`save_optimizer_state` wrote in ``folder``."""
    folder = Path(folder)
    if not (folder / OPTIMIZER_TENSORS).is_file() or not (folder / OPTIMIZER_META).is_file():
        raise FileNotFoundError(f"{folder} has no optimiser state ({OPTIMIZER_TENSORS} + {OPTIMIZER_META})")
    meta = json.loads((folder / OPTIMIZER_META).read_text())
    state = {int(param): dict(values) for param, values in meta["state"].items()}
    for key, value in load_file(str(folder / OPTIMIZER_TENSORS)).items():
        _, param, name = key.split(".", 2)
        state[int(param)][name] = value
    try:
        optimizer.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
    except ValueError as e:
        raise ValueError(f"optimiser state in {folder} does not fit this optimiser ({e}); build the optimiser over "
                         f"the same trainable parameters, in the same order, as the run that saved it") from None
