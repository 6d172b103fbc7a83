"""The features the probes read (``vtrl.probes``), one row per step of a replay (``vtrl.data.counterfactual``).

| feature | the row of step t | width |
|---|---|---|
| ``camera`` | the camera image area-averaged to ``camera_size``^2 pixels, RGB in [0, 1] | 3 camera_size^2 |
| ``proprio`` | ``proprio`` of steps t - H + 1 .. t (the window rule at stride 1, clamped to the first step) | 22 H |
| ``tactile`` | both tactile images area-averaged by ``tactile_pool``, RGB in [0, 1] | 2 * 3 (h/p)(w/p) |
| ``tactile_depth``, ``tactile_shear`` | (``extras``) both pads' indentation (mm) and shear (mm), pooled alike | 2 (h/p)(w/p) x 1, 2 |
| ``vt_muse``, ``vt_muse-<name>`` | a frozen encoder's feature (mu_p; mean_i s_i for "Stage I only") of the window ending at t (``VTMuseTransform``: the one window rule, as BC and the env path), one per entry of ``encoders`` | Z |
| ``act_tactile_tokens`` | the tactile tokens of an ``act-visuotactile`` policy's observation encoder, flattened, with ``policy`` | ht 2wt D |

Features without their input (no ``encoders``, no ``policy``) are not computed: what is given is probed.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tensordict import TensorDict

from encoders import ENCODER_KINDS, find_checkpoint
from vtrl.data.samplers import window_rows
from vtrl.policies import ACTPolicy
from vtrl.transforms import VTMuseTransform

#: Features computed from the observations alone, and the optional raw extras.
BASE_FEATURES = ("camera", "proprio", "tactile")
EXTRAS = ("tactile_depth", "tactile_shear")
#: The names an encoder's feature may take: ``vt_muse``, or ``vt_muse-<name>`` (e.g. an ablation's).
ENCODER_FEATURE = re.compile(r"vt_muse(-[A-Za-z0-9_.]+)*")


@dataclass
class FeatureConfig:
    """How the raw features are reduced to a row per step."""

    camera_size: int = 16
    """Side of the area-averaged camera image (64 -> 16: 768 values)."""
    tactile_pool: int = 4
    """Area-averaging factor of the tactile images and maps (48 x 36 -> 12 x 9)."""
    proprio_history: int = 5
    """Steps of proprio per row, the newest last (5: a quarter second at 20 Hz)."""
    extras: tuple[str, ...] = ()
    """Optional raw features among ``EXTRAS``."""

    def __post_init__(self):
        self.extras = tuple(self.extras)
        unknown = sorted(set(self.extras) - set(EXTRAS))
        if unknown:
            raise ValueError(f"extras: expected some of {list(EXTRAS)}, found {unknown}")
        if min(self.camera_size, self.tactile_pool, self.proprio_history) < 1:
            raise ValueError(f"camera_size, tactile_pool and proprio_history must be >= 1, found {self.camera_size}, "
                             f"{self.tactile_pool} and {self.proprio_history}")


def _pool(x: np.ndarray, size: tuple[int, int], scale: float = 1.0) -> torch.Tensor:
    """(T, h, w) or (T, h, w, C) -> (T, C * size[0] * size[1]) float32, area-averaged, divided by ``scale``
    (255: uint8 images to [0, 1])."""
    maps = torch.as_tensor(x).float() / scale
    maps = maps[:, None] if maps.ndim == 3 else maps.permute(0, 3, 1, 2)  # (T, C, h, w)
    return F.adaptive_avg_pool2d(maps, size).flatten(1)


class ProbeFeatures:
    """Computes every feature it can for replays' steps: ``features([steps, ...]) -> [{name: (T, D) float32}, ...]``,
    one dict per replay. The replays of a call go through the encoder together (one batch per step).

    Args:
        config: the raw features' reduction.
        task: the task's name, for the encoder's task id (its checkpoint's task list).
        encoders: feature name (``ENCODER_FEATURE``) -> an encoder checkpoint or run folder, probed in that order.
        policy: an ``act-visuotactile`` policy or BC run folder (``act_tactile_tokens``), or None.
        device: where the encoder and the policy run.
    """

    def __init__(self, config: FeatureConfig, task: str, encoders: Mapping[str, str | Path] | None = None,
                 policy: str | Path | None = None, device: torch.device | str = "cpu"):
        self.config, self.device = config, torch.device(device)
        encoders = dict(encoders or {})
        bad = [name for name in encoders if not ENCODER_FEATURE.fullmatch(name)]
        if bad:
            raise ValueError(f"encoders: expected feature names 'vt_muse' or 'vt_muse-<name>' (letters, digits, '_', "
                             f"'.', single '-' between parts), found {bad}: rename them")
        self.transforms = {name: VTMuseTransform.from_checkpoint(find_checkpoint(path, ENCODER_KINDS), task,
                                                                 device=self.device)
                           for name, path in encoders.items()}
        self.policy = None
        if policy is not None:
            self.policy = ACTPolicy.from_pretrained(policy).to(self.device)
            if self.policy.config.variant != "act-visuotactile":
                raise ValueError(f"policy {policy}: expected an act-visuotactile policy (its tactile tokens are "
                                 f"probed), found variant {self.policy.config.variant!r}")

    @property
    def names(self) -> list[str]:
        """The features computed, in order."""
        return [*BASE_FEATURES, *self.config.extras, *self.transforms, *(["act_tactile_tokens"] if self.policy else [])]

    def __call__(self, replays: list[dict[str, np.ndarray]]) -> list[dict[str, torch.Tensor]]:
        out = [self._raw(steps) for steps in replays]
        for name, transform in self.transforms.items():
            for features, vt in zip(out, self._vt_muse(transform, replays)):
                features[name] = vt
        return [{k: v.float() for k, v in features.items()} for features in out]

    def _raw(self, steps: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        """Every feature but the encoders' of one replay."""
        cfg, (h, w) = self.config, steps["tactile_left"].shape[1:3]
        tactile_size = (max(1, h // cfg.tactile_pool), max(1, w // cfg.tactile_pool))
        T = len(steps["proprio"])
        history = window_rows(torch.arange(T), torch.zeros(T, dtype=torch.int64), cfg.proprio_history, 1)  # (T, H)
        out = {
            "camera": _pool(steps["rgb"], (cfg.camera_size, cfg.camera_size), 255.0),  # (T, 3 s^2)
            "proprio": torch.as_tensor(steps["proprio"])[history].flatten(1),  # (T, 22 H)
            "tactile": torch.cat([_pool(steps[f"tactile_{s}"], tactile_size, 255.0) for s in ("left", "right")], 1),
        }
        for extra in cfg.extras:
            out[extra] = torch.cat([_pool(steps[f"{extra}_{s}"], tactile_size) for s in ("left", "right")], 1)
        if self.policy is not None:
            keys = self.policy.config.observation_keys
            out["act_tactile_tokens"] = torch.cat([
                self.policy.tactile_tokens({k: steps[k][i:i + 128] for k in keys}).flatten(1).cpu()  # (b, ht 2wt D)
                for i in range(0, T, 128)])
        return out

    @torch.no_grad()
    def _vt_muse(self, transform: VTMuseTransform, replays: list[dict[str, np.ndarray]]) -> list[torch.Tensor]:
        """(T_r, Z) per replay: ``transform``'s features of the replays as one batch of trajectories
        (``VTMuseTransform.forward``), each padded to the longest by repeating its last frame (the windows are
        causal: a step's feature never reads a later frame)."""
        cfg, keys = transform.encoder.cfg, ("rgb", "tactile_left", "tactile_right")
        found = (replays[0]["rgb"].shape[1], tuple(replays[0]["tactile_left"].shape[1:3]))
        if found != (cfg.image_size, tuple(cfg.tactile_size)):
            raise ValueError(f"the encoder reads {cfg.image_size}-pixel camera images and {tuple(cfg.tactile_size)} "
                             f"tactile images, the replays hold {found[0]} and {found[1]}: replay with the encoder's "
                             f"image_size and tactile_shape")
        lengths = [len(steps["rgb"]) for steps in replays]
        pad = [np.minimum(np.arange(max(lengths)), n - 1) for n in lengths]  # (T,) frame index per replay
        trajectories = TensorDict({k: torch.as_tensor(np.stack([steps[k][i] for steps, i in zip(replays, pad)]))
                                   for k in keys}, batch_size=[len(replays), max(lengths)])  # (R, T)
        features = transform(trajectories).get("vt_feature").cpu()  # (R, T, Z)
        return [f[:n] for f, n in zip(features, lengths)]
