"""Behaviour cloning's data-side pieces: normalisation statistics, frozen VT-MUSE features for the
training samples, and a resumable training-state folder.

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
from vtrl.data.samplers import WindowSampler
from vtrl.policies import ACTPolicy
from vtrl.policies.act_policy import CHECKPOINT_KIND, IMAGE_KEYS
from vtrl.run_info import RunInfo


@torch.no_grad()
def normalization_stats(ds: Dataset, rows: torch.Tensor, keys: tuple[str, ...],
                        vt_feature: torch.Tensor | None = None) -> dict[str, dict[str, torch.Tensor]]:
    """Mean and standard deviation over the given rows of each key a policy standardises (LeRobot's
    convention): per dimension for ``proprio``, ``action`` and ``vt_feature`` (``vt_feature``: the
    precomputed features of those rows, (len(rows), Z), see :func:`vt_features`), per channel for the
    images (uint8 HWC, in the [0, 1] units the policy feeds its network), each (3,).
    ``keys``: ``ACTConfig.normalized_keys``."""
    stats = {}
    for key in keys:
        if key == "vt_feature":
            if vt_feature is None or len(vt_feature) != len(rows):
                raise ValueError(f"vt_feature statistics need the features of the {len(rows)} rows; found "
                                 f"{None if vt_feature is None else tuple(vt_feature.shape)}: pass vt_features(...)")
            values = vt_feature.double()  # (N, Z)
            mean, var = values.mean(0), values.var(0, unbiased=False)
        elif key in IMAGE_KEYS:
            total = torch.zeros(3, dtype=torch.float64)
            squares = torch.zeros(3, dtype=torch.float64)
            for chunk in rows.split(256):  # chunked: a split's frames as float64 would not fit in memory
                pixels = torch.as_tensor(ds.td[key][chunk]).reshape(-1, 3).double() / 255.0  # (n * H * W, 3)
                total += pixels.sum(0)
                squares += pixels.pow(2).sum(0)
            count = len(rows) * ds.td[key][0].numel() // 3
            mean = total / count
            var = (squares / count - mean.pow(2)).clamp_min(0.0)
        else:
            values = torch.as_tensor(ds.td[key][rows]).double()  # (N, d)
            mean, var = values.mean(0), values.var(0, unbiased=False)
        stats[key] = {"mean": mean.float(), "std": var.sqrt().float()}
    return stats


@torch.no_grad()
def vt_features(ds: Dataset, rows: torch.Tensor, encoder: VTMuseEncoder, task_id: int, batch_size: int = 64) -> torch.Tensor:
    """The frozen encoder's feature mu_p of the window ending at each row, (len(rows), D) float32.

    Windows are built as in pretraining (``WindowSampler``: L slots at stride s, the first frame
    repeated before the episode's start), which is also what ``VTMuseTransform`` keeps online.
    """
    cfg = encoder.cfg
    sampler = WindowSampler(rows, ds.episode_start, cfg.window_length, cfg.stride)
    out = []
    for chunk in rows.split(batch_size):
        idx = sampler.window_indices(chunk)  # (b, L)
        window = {k: torch.as_tensor(ds.td[k][idx.reshape(-1)]).reshape(*idx.shape, *ds.td[k].shape[1:])
                  for k in ("rgb", "tactile_left", "tactile_right")}
        window["task_id"] = torch.full((len(chunk),), task_id, dtype=torch.int64)
        out.append(encoder.encode(window))  # (b, D)
    return torch.cat(out)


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
