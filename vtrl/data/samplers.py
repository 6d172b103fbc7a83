"""Training samples drawn from a dataset through TorchRL replay buffers.

Two kinds of sample, each a TorchRL ``Sampler`` over the dataset's memory-mapped rows
(``TensorStorage``), so that a sample reads only the rows it needs, never whole episodes:

* **windows** for the encoder: ``L`` slots at stride ``s`` ending at a target step t, i.e. steps
  t-(L-1)s, ..., t-s, t (oldest first). Slots before the episode's first step repeat that first
  step. This rule, :func:`window_rows`, is the one every window follows: pretraining's, BC's features
  (``vtrl.bc.vt_features``) and ``VTMuseTransform``'s, online and offline. With the windows come the
  depth changes between adjacent slots,
  ``delta_depth_* = D[:, 1:] - D[:, :-1]`` (B, L-1, h, w), for both pads (zero between padded slots).
* **chunks** for ACT: the observation at t and the next K actions a_t ... a_{t+K-1}, with
  ``action_is_pad`` True past the episode's last step (those actions repeat the last one).

TorchRL's ``SliceSampler`` draws contiguous slices and pads with zeros; windows need strided slots
and padding by repetition, so these samplers compute their indices from each row's episode bounds.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.data import ReplayBuffer, TensorStorage
from torchrl.data.replay_buffers.samplers import Sampler

from vtrl.data.dataset import Dataset

OBS_KEYS = ("rgb", "tactile_left", "tactile_right", "tactile_depth_left", "tactile_depth_right", "proprio", "task_id")


def window_rows(targets: torch.Tensor, first: torch.Tensor, window: int, stride: int) -> torch.Tensor:
    """The window rule: rows t (*,) and the first rows of their episodes (*,) -> (*, L) rows
    t-(L-1)s, ..., t-s, t (oldest first), each clamped to its episode's first row."""
    offsets = torch.arange(window - 1, -1, -1, device=targets.device) * stride  # (L,)
    return torch.maximum(targets[..., None] - offsets, first[..., None])  # (*, L)


class _TargetSampler(Sampler):
    """Draws target rows uniformly (with replacement) from a candidate set, reproducibly."""

    def __init__(self, targets: torch.Tensor, seed: int = 0):
        super().__init__()
        if targets.numel() == 0:
            raise ValueError("no rows to sample from: the chosen task/split holds no episodes")
        self.targets = targets.to(torch.int64)
        self.generator = torch.Generator().manual_seed(seed)

    def draw(self, batch_size: int) -> torch.Tensor:
        pick = torch.randint(len(self.targets), (batch_size,), generator=self.generator)
        return self.targets[pick]  # (B,)

    def _empty(self):
        pass

    def dumps(self, path):
        pass

    def loads(self, path):
        pass

    def state_dict(self) -> dict:
        return {"generator": self.generator.get_state()}

    def load_state_dict(self, state_dict: dict) -> None:
        self.generator.set_state(state_dict["generator"])


class WindowSampler(_TargetSampler):
    """Indices (B * L,) of windows of ``window`` slots at ``stride`` ending at random target rows."""

    def __init__(self, targets: torch.Tensor, episode_start: torch.Tensor, window: int, stride: int, seed: int = 0):
        super().__init__(targets, seed)
        if window < 1 or stride < 1:
            raise ValueError(f"window and stride must be >= 1, got window={window}, stride={stride}")
        self.episode_start = episode_start
        self.window, self.stride = window, stride

    def window_indices(self, targets: torch.Tensor) -> torch.Tensor:
        """(B,) target rows -> (B, L) rows, clamped to each episode's first row (:func:`window_rows`)."""
        return window_rows(targets, self.episode_start[targets], self.window, self.stride)

    def sample(self, storage, batch_size: int):
        return self.window_indices(self.draw(batch_size)).reshape(-1), {}


class ChunkSampler(_TargetSampler):
    """Indices (B,) of random target rows; the action chunk is gathered separately (it is small)."""

    def sample(self, storage, batch_size: int):
        return self.draw(batch_size), {}


class WindowLoader:
    """Batches of windows for the encoder: ``next(loader)`` -> TensorDict with batch size (B,):

    ``rgb`` (B, L, H, W, 3), ``tactile_left``/``tactile_right`` (B, L, h, w, 3),
    ``tactile_depth_*`` (B, L, h, w), ``delta_depth_*`` (B, L-1, h, w), ``proprio`` (B, L, d),
    ``task_id`` (B,) and ``index`` (B, L), the dataset rows of the slots.
    """

    def __init__(self, ds: Dataset, rows: torch.Tensor, window: int, stride: int, batch_size: int, seed: int = 0):
        ds.require(OBS_KEYS, "the encoder's windows")
        self.window = window
        self.batch_size = batch_size
        self.sampler = WindowSampler(rows, ds.episode_start, window, stride, seed)
        storage = TensorStorage(ds.td.select(*OBS_KEYS))
        self.buffer = ReplayBuffer(storage=storage, sampler=self.sampler, batch_size=batch_size)

    def __iter__(self):
        return self

    def __next__(self) -> TensorDict:
        flat, info = self.buffer.sample(return_info=True)  # (B * L,)
        b, L = self.batch_size, self.window
        out = TensorDict({k: flat[k].reshape(b, L, *flat[k].shape[1:]) for k in OBS_KEYS}, batch_size=[b])
        out["task_id"] = out["task_id"][:, -1]  # (B,) one task per window
        out["index"] = info["index"].reshape(b, L)
        for side in ("left", "right"):
            depth = out[f"tactile_depth_{side}"]  # (B, L, h, w)
            out[f"delta_depth_{side}"] = depth[:, 1:] - depth[:, :-1]  # (B, L-1, h, w)
        return out


class ChunkLoader:
    """Batches for ACT: ``next(loader)`` -> TensorDict (B,) with the observation keys at t,
    ``action`` (B, K, A) = a_t ... a_{t+K-1} and ``action_is_pad`` (B, K) (True past the episode's end,
    where the action repeats the episode's last one), plus ``index`` (B,), the rows t.
    """

    def __init__(self, ds: Dataset, rows: torch.Tensor, chunk: int, batch_size: int, seed: int = 0, keys=OBS_KEYS):
        if chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {chunk}")
        ds.require(keys, "ACT's observations")
        self.chunk = chunk
        self.actions = ds.td["action"]  # (N, A) memory-mapped; a chunk reads K of these rows
        self.episode_end = ds.episode_end
        self.sampler = ChunkSampler(rows, seed)
        self.buffer = ReplayBuffer(storage=TensorStorage(ds.td.select(*keys)), sampler=self.sampler, batch_size=batch_size)

    def chunk_indices(self, targets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B,) rows t -> ((B, K) action rows clamped to the episode's end, (B, K) padding mask)."""
        idx = targets[:, None] + torch.arange(self.chunk)[None, :]  # (B, K)
        end = self.episode_end[targets][:, None]  # (B, 1)
        return torch.minimum(idx, end), idx > end

    def __iter__(self):
        return self

    def __next__(self) -> TensorDict:
        out, info = self.buffer.sample(return_info=True)  # (B,)
        targets = info["index"]
        rows, is_pad = self.chunk_indices(targets)
        out["action"] = self.actions[rows.reshape(-1)].reshape(*rows.shape, -1)  # (B, K, A)
        out["action_is_pad"] = is_pad
        out["index"] = targets
        return out
