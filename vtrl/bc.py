"""Behaviour cloning's data-side pieces: normalisation statistics, frozen VT-MUSE features for the
training samples, the validation loss, and a resumable training-state folder.

A BC run folder's ``checkpoint/`` is the policy's checkpoint folder (``encoders.checkpoint``: weights with
the normalisation statistics, readable by ``ACTPolicy.from_pretrained``) holding, for resuming, the
optimiser and trainer state (step and random-generator states), and the run's ``run.json``
(``vtrl.run_info.RunInfo``: the task, the dataset, the encoder checkpoint for ``act-vt-muse``). It is
published atomically, so a kill leaves the previous checkpoint whole.
"""

from __future__ import annotations

from pathlib import Path

import torch

from encoders import VTMuseEncoder
from encoders.checkpoint import load_optimizer, read_checkpoint
from vtrl.data.dataset import Dataset
from vtrl.data.samplers import ChunkLoader, window_rows
from vtrl.policies import ACTPolicy
from vtrl.policies.act_policy import CHECKPOINT_KIND, IMAGE_KEYS
from vtrl.policies.normalization import RunningMeanStd
from vtrl.run_info import RunInfo


@torch.no_grad()
def normalization_stats(ds: Dataset, rows: torch.Tensor, keys: tuple[str, ...],
                        vt_feature: torch.Tensor | None = None) -> dict[str, dict[str, torch.Tensor]]:
    """Mean and standard deviation over the given rows of each key a policy standardises (LeRobot's
    convention): per dimension for ``proprio``, ``action`` and ``vt_feature`` (``vt_feature``: the
    precomputed features of those rows, (len(rows), Z), see :func:`vt_features`), per channel for the
    images (uint8 HWC, in the [0, 1] units the policy feeds its network), each (3,).
    ``keys``: ``ACTConfig.normalized_keys``. Accumulated 256 rows at a time (``RunningMeanStd``): a split's
    frames as float64 would not fit in memory."""
    if "vt_feature" in keys and (vt_feature is None or len(vt_feature) != len(rows)):
        raise ValueError(f"vt_feature statistics need the features of the {len(rows)} rows; found "
                         f"{None if vt_feature is None else tuple(vt_feature.shape)}: pass vt_features(...)")
    stats = {}
    for key in keys:
        values = vt_feature if key == "vt_feature" else ds.td[key]  # (N, ...) or memory-mapped (rows of ds)
        running = RunningMeanStd(3 if key in IMAGE_KEYS else values.shape[-1], dtype=torch.float64)
        for i in range(0, len(rows), 256):
            chunk = values[i:i + 256] if key == "vt_feature" else torch.as_tensor(values[rows[i:i + 256]])
            running.update(chunk.double() / 255.0 if key in IMAGE_KEYS else chunk)  # (n, d) or (n, H, W, 3)
        stats[key] = {"mean": running.mean.float(), "std": running.var.sqrt().float()}
    return stats


@torch.no_grad()
def vt_features(ds: Dataset, rows: torch.Tensor, encoder: VTMuseEncoder, task_id: int, batch_size: int = 64) -> torch.Tensor:
    """The frozen encoder's feature mu_p of the window ending at each row, (len(rows), D) float32.

    Windows follow the one window rule (``vtrl.data.samplers.window_rows``: L slots at stride s, the
    first frame repeated before the episode's start), as in pretraining and in ``VTMuseTransform``.
    """
    cfg = encoder.cfg
    out = []
    for chunk in rows.split(batch_size):
        idx = window_rows(chunk, ds.episode_start[chunk], cfg.window_length, cfg.stride)  # (b, L)
        window = {k: torch.as_tensor(ds.td[k][idx.reshape(-1)]).reshape(*idx.shape, *ds.td[k].shape[1:])
                  for k in ("rgb", "tactile_left", "tactile_right")}
        window["task_id"] = torch.full((len(chunk),), task_id, dtype=torch.int64)
        out.append(encoder.encode(window))  # (b, D)
    return torch.cat(out)


@torch.no_grad()
def validation_l1(policy: ACTPolicy, ds: Dataset, rows: torch.Tensor, features: torch.Tensor | None = None,
                  batch_size: int = 256) -> float:
    """The L1 loss of the acting policy (``eval()``: z = 0, no dropout) on the action chunks that start
    at ``rows`` (the held-out split), over their non-padded steps: the validation loss BC budgets are
    chosen by. ``features``: the frozen VT-MUSE features of ``rows`` (``act-vt-muse``, :func:`vt_features`)."""
    keys = tuple(k for k in policy.observation_keys if k != "vt_feature")
    chunks = ChunkLoader(ds, rows, policy.config.chunk_size, batch_size, keys=keys)
    training = policy.training
    policy.eval()
    total = steps = 0.0
    for start in range(0, len(rows), batch_size):
        targets = rows[start:start + batch_size]  # (b,)
        action_rows, is_pad = chunks.chunk_indices(targets)  # (b, K) each
        batch = {k: torch.as_tensor(ds.td[k][targets]) for k in keys}
        batch["action"] = ds.td["action"][action_rows.reshape(-1)].reshape(*action_rows.shape, -1)  # (b, K, A)
        batch["action_is_pad"] = is_pad
        if features is not None:
            batch["vt_feature"] = features[start:start + batch_size]  # (b, D)
        valid = float((~is_pad).sum())
        total += policy(batch)[1]["l1_loss"] * valid
        steps += valid
    policy.train(training)
    return total / max(steps, 1.0)


def save_training_state(folder: str | Path, policy: ACTPolicy, optimizer, run: RunInfo, trainer: dict) -> Path:
    """Publish the policy with the run's ``run.json`` and the optimiser and trainer state at ``folder``."""
    return policy.save_pretrained(folder, optimizer=optimizer, trainer=trainer, beside=[run.write])


def load_training_state(folder: str | Path, optimizer) -> dict:
    """Restore the optimiser from ``folder`` and return the trainer state (step, generator states)."""
    ckpt = read_checkpoint(folder, CHECKPOINT_KIND)
    if ckpt.trainer is None:
        raise ValueError(f"{ckpt.path} holds a policy without trainer state, not the checkpoint of a BC run: "
                         f"resume into the --out that wrote it, or start in a fresh --out")
    load_optimizer(ckpt, optimizer)
    return ckpt.trainer
