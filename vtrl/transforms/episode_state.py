"""`EpisodeStateTransform`: the base of the transforms that keep per-env episode state in buffers.

TorchRL's ``Transform.clone`` copies the buffer dict, not the tensors in it, and the stateful transforms
update their state in place (``self.steps += 1``, ``history[rows] = ...``). So the clone of a transform that
has run would share its state with the original, and ``TransformedEnv(eval_env, train_env.transform.clone())``
would overwrite the training env's history at the eval env's first reset. A clone of this base starts with
no state, as a new transform does: its first reset allocates its own.
"""

from __future__ import annotations

from typing import ClassVar

import torch
from torchrl.envs.transforms import Transform


class EpisodeStateTransform(Transform):
    """A transform whose per-env state lives in the buffers named ``STATE`` (``None`` until the first full
    reset, which allocates them for the batch shape it records in ``batch_shape``)."""

    #: Names of the buffers holding per-env state; a subclass lists its own.
    STATE: ClassVar[tuple[str, ...]] = ()

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        for name in self.STATE:
            self.register_buffer(name, None, persistent=False)
        self.batch_shape: torch.Size | None = None

    def clone(self) -> EpisodeStateTransform:
        """A copy sharing the frozen modules and configuration, with no episode state: reset it before use."""
        copy = super().clone()  # its own buffer dict, the same tensors in it
        for name in self.STATE:
            setattr(copy, name, None)  # replaces the entry of the copy's dict; the original keeps its tensor
        copy.batch_shape = None
        return copy
