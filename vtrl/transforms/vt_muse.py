"""`VTMuseTransform`: the frozen VT-MUSE encoder as a stateful TorchRL transform writing ``vt_feature``.

Per environment it keeps a history of per-frame tokens, not frames:

    ring buffer of N = (L-1)*s + 1 frames     visual (B, N, D), tactile (B, N, D); frame t of an episode in slot t % N
    each step:   v_t, h_t = encode_frames(rgb_t, tactile_left_t, tactile_right_t)      one ViT pass per frame
                 window = window_rows(t, 0): frames t-(L-1)s, ..., t-s, t (oldest first), clamped to the
                 episode's first frame  ->  encode_tokens(V, H, c) = mu_p (B, Z)
    at a reset:  t = 0, the first frame's tokens in slot 0 (the rule reads it for every slot before the start)

``window_rows`` (``vtrl/data/samplers.py``) is the one window rule: the training windows, BC's features and
both paths here follow it, so the features the policy trains on are the ones it sees in the env.

``encode_tokens`` replaces the visual tokens of the last K slots by the learnt mask tokens, as Stage II
training does (``VTMuseEncoder.condition``), so the visual tokens of the newest K frames are stored but
not read until they age into the visible slots.

Built like TorchRL's ``R3MTransform``/``VIPTransform`` (a frozen network under ``no_grad``, an exact
``transform_observation_spec``, reset observations encoded in ``_reset``, construction separate from
loading), with three departures: no ``Compose`` of preprocessing, because the encoder takes the env's
uint8 images and normalises them itself; the encoder is put in ``eval()`` mode and kept there (R3M/VIP
never call it); and the transform is stateful, like ``CatFrames``, because the feature reads a window.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.data.tensor_specs import Composite, TensorSpec, Unbounded
from torchrl.envs.transforms.utils import _get_reset

from encoders import load_encoder, read_model
from vtrl.data.samplers import window_rows
from vtrl.training.device import autocast, compile_modules
from vtrl.transforms.episode_state import EpisodeStateTransform

OUT_KEY = "vt_feature"


class FrameEncodingCounter:
    """Counts the images that pass through an encoder's frame ViTs, by forward hooks, while active.

    ``visual``: RGB frames through ``encoder.visual``; ``tactile``: frames (a left + right pair each)
    through ``encoder.tactile``. Independent of who calls the ViTs (the transform, ``encode``, a test)::

        with FrameEncodingCounter(transform.encoder) as count:
            env.rollout(10)
        count.visual, count.tactile
    """

    def __init__(self, encoder: nn.Module):
        self.encoder, self.visual, self.tactile, self._hooks = encoder, 0, 0, []

    def _hook(self, name: str):
        def count(module, args, output):
            setattr(self, name, getattr(self, name) + output.shape[0])  # output (N, D): N frames
        return count

    def __enter__(self) -> FrameEncodingCounter:
        self._hooks = [self.encoder.visual.register_forward_hook(self._hook("visual")),
                       self.encoder.tactile.register_forward_hook(self._hook("tactile"))]
        return self

    def __exit__(self, *exc) -> None:
        for hook in self._hooks:
            hook.remove()
        self._hooks = []


def encoder_task_id(path: str | Path, task: str) -> int:
    """Index of the task named ``task`` in the task list that pretraining stored with the encoder
    checkpoint at ``path`` (``tasks`` of its config, ``encoders.build``): the ``task_id`` it conditions on."""
    tasks = read_model(path)[1].config["tasks"]
    if tasks is None:
        raise ValueError(f"checkpoint {path} stores no task list (its config's 'tasks'); it was not written by "
                         f"recipes/pretrain.py: build VTMuseTransform(load_encoder(path), task_id=...) with the "
                         f"task index it was trained with")
    if task not in tasks:
        raise ValueError(f"task {task!r} is not in the task list of checkpoint {path}: expected one of {tasks}; "
                         f"use an encoder pretrained on this task")
    return tasks.index(task)


def encoder_device(encoder: nn.Module) -> torch.device:
    """Where ``encoder``'s parameters (else its buffers) are; the CPU for a module with neither."""
    return next(itertools.chain(encoder.parameters(), encoder.buffers()), torch.empty(0)).device


class VTMuseTransform(EpisodeStateTransform):
    """Writes ``vt_feature`` (*batch, Z) float32, the frozen encoder's feature of the window ending at
    the current step, into every reset and step output.

    Args:
        encoder: a deployable encoder (``encoders.load_encoder(path)``: ``VTMuseEncoder``, or the
            ``Stage1Model`` of the "Stage I only" ablation); anything with ``cfg``, ``feature_dim``,
            ``encode_frames`` and ``encode_tokens``. It is frozen in place: ``eval()``, no gradients.
        task_id: the task index c the encoder conditions on (an index into the checkpoint's task list;
            envs do not emit it): an int for every env, or a tensor of the env's batch shape.
        rgb_key, tactile_left_key, tactile_right_key: the observation keys read.
        out_key: where the feature goes.
        device: where the encoder runs and the history lives (None: where the encoder is); the frames move there
            and the features come back to the env's device, float32.
        amp: "bf16" runs the encoder under bfloat16 autocast (``vtrl.training.device.autocast``); the history
            and the features stay float32. "none": float32 throughout.
        compile: ``torch.compile`` the encoder's frame ViTs (``visual``, ``tactile``), the per-step cost
            (``compile_modules``; in place).

    Use it on the batched side of a ``SerialEnv``/``ParallelEnv`` so that each step's frames of all
    envs are encoded in one batch: ``TransformedEnv(ParallelEnv(n, make_env), VTMuseTransform(...))``.
    Outside an env, ``forward`` computes the same features from recorded trajectories. A ``clone()`` starts
    with no history (``EpisodeStateTransform``), so ``TransformedEnv(eval_env, train_env.transform.clone())``
    leaves the training env's features alone.
    """

    #: The history, allocated at the first full reset: tokens (B, N, D) x 2 and each env's step t in its
    #: episode (the newest frame's), (B,).
    STATE = ("visual_history", "tactile_history", "steps")

    def __init__(self, encoder: nn.Module, task_id: int | torch.Tensor = 0, *, rgb_key: str = "rgb",
                 tactile_left_key: str = "tactile_left", tactile_right_key: str = "tactile_right",
                 out_key: str = OUT_KEY, device: torch.device | str | None = None, amp: str = "none",
                 compile: bool = False):
        missing = [a for a in ("cfg", "feature_dim", "encode_frames", "encode_tokens") if not hasattr(encoder, a)]
        if not isinstance(encoder, nn.Module) or missing:
            raise TypeError(f"encoder: expected a deployable encoder module (encoders.load_encoder(path)), found "
                            f"{type(encoder).__name__} lacking {missing}")
        super().__init__(in_keys=[rgb_key, tactile_left_key, tactile_right_key], out_keys=[out_key])
        self.encoder = encoder.eval().requires_grad_(False)
        cfg = encoder.cfg
        self.window_length, self.stride = cfg.window_length, cfg.stride
        self.history_length = (cfg.window_length - 1) * cfg.stride + 1  # N frames span one window
        task_id = torch.as_tensor(task_id)
        if task_id.dtype not in (torch.int64, torch.int32, torch.int16, torch.uint8):
            raise TypeError(f"task_id: expected an int or an integer tensor, found {task_id.dtype}")
        if task_id.numel() and (int(task_id.min()) < 0 or int(task_id.max()) >= cfg.num_tasks):
            raise ValueError(f"task_id: expected values in [0, num_tasks={cfg.num_tasks}), found {task_id.tolist()}; "
                             f"use the task's index in the checkpoint's task list (VTMuseTransform.from_checkpoint)")
        self.register_buffer("task_id", task_id.long(), persistent=False)
        autocast(encoder_device(encoder), amp)  # checks amp now, not at the first step
        self.amp = amp
        self.to(device if device is not None else encoder_device(encoder))
        if compile:  # the frame ViTs of a deployable encoder, the per-step cost
            compile_modules(True, encoder.visual, encoder.tactile)

    @classmethod
    def from_checkpoint(cls, path: str | Path, task: str, **kwargs) -> VTMuseTransform:
        """The transform of the encoder checkpoint at ``path`` for the task named ``task``, whose id is its
        index in the task list that pretraining stored with the checkpoint (``encoder_task_id``)."""
        return cls(load_encoder(path), task_id=encoder_task_id(path, task), **kwargs)

    @property
    def feature_dim(self) -> int:
        return self.encoder.feature_dim

    def train(self, mode: bool = True) -> VTMuseTransform:
        """The transform may switch modes; the frozen encoder stays in eval mode."""
        super().train(mode)
        self.encoder.eval()
        return self

    # --- specs -----------------------------------------------------------------------------------------

    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        if not isinstance(observation_spec, Composite):
            raise ValueError(f"VTMuseTransform: expected a Composite observation spec, found "
                             f"{type(observation_spec).__name__}")
        cfg, batch = self.encoder.cfg, observation_spec.shape
        expected = {self.in_keys[0]: (cfg.image_size, cfg.image_size, 3),
                    self.in_keys[1]: (*cfg.tactile_size, 3), self.in_keys[2]: (*cfg.tactile_size, 3)}
        for key, shape in expected.items():
            if key not in observation_spec.keys(True, True):
                raise KeyError(f"VTMuseTransform reads {key!r}, which the env's observation spec lacks "
                               f"(it has {list(observation_spec.keys(True, True))}); pass the right key names")
            spec = observation_spec[key]
            if tuple(spec.shape) != (*batch, *shape) or spec.dtype != torch.uint8:
                raise ValueError(f"observation {key!r}: expected {(*batch, *shape)} uint8 for this encoder, found "
                                 f"{tuple(spec.shape)} {spec.dtype}; make the env with image_size={cfg.image_size}, "
                                 f"tactile_shape={tuple(cfg.tactile_size)}")
        device = observation_spec[self.in_keys[0]].device
        observation_spec[self.out_keys[0]] = Unbounded(shape=(*batch, self.feature_dim), dtype=torch.float32,
                                                       device=device)
        return observation_spec

    # --- the env path: reset and step -----------------------------------------------------------------

    def _frames(self, tensordict: TensorDictBase) -> list[torch.Tensor]:
        """The frames of ``tensordict``, each flattened to (B, ...) over its batch dims, on the encoder's device."""
        device = self.task_id.device
        frames = []
        for key in self.in_keys:
            x = tensordict.get(key, None)
            if x is None:
                raise KeyError(f"VTMuseTransform: {key!r} missing from the env output (keys "
                               f"{list(tensordict.keys(True, True))}); pass the env's key names")
            frames.append(x.reshape(-1, *x.shape[tensordict.batch_dims:]).to(device))  # (B, ...)
        return frames

    def _task_ids(self, batch_shape: torch.Size) -> torch.Tensor:
        if self.task_id.ndim and self.task_id.shape != batch_shape:
            raise ValueError(f"task_id: expected an int or a tensor of the env batch shape {tuple(batch_shape)}, "
                             f"found shape {tuple(self.task_id.shape)}")
        return self.task_id.expand(batch_shape).reshape(-1)  # (B,)

    def _encode_frames(self, frames: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """Visual and tactile tokens of single frames, (B, D) each, float32 whatever ``amp``."""
        with autocast(self.task_id.device, self.amp):
            v, h = self.encoder.encode_frames(*frames)
        return v.float(), h.float()

    def _features(self) -> torch.Tensor:
        """mu_p of every env's current window, (B, Z) float32."""
        frames = window_rows(self.steps, torch.zeros_like(self.steps), self.window_length, self.stride)  # (B, L)
        envs = torch.arange(len(self.steps), device=frames.device)[:, None]  # (B, 1)
        slots = frames % self.history_length  # (B, L) ring slots, oldest first
        V, H = self.visual_history[envs, slots], self.tactile_history[envs, slots]  # (B, L, D) each
        with autocast(self.task_id.device, self.amp):
            return self.encoder.encode_tokens(V, H, self._task_ids(self.batch_shape)).float()  # (B, Z)

    def _write(self, tensordict: TensorDictBase, features: torch.Tensor) -> TensorDictBase:
        out = features.reshape(*tensordict.batch_size, -1).to(tensordict.device or features.device)  # (*batch, Z)
        tensordict.set(self.out_keys[0], out)
        return tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        """Fills the history of every env that resets with its first frame, then writes the features."""
        with torch.inference_mode():  # the history lives in inference mode; the features leave it as a copy
            features = self._reset_history(tensordict, tensordict_reset)
        return self._write(tensordict_reset, features.clone())

    def _reset_history(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> torch.Tensor:
        reset_key = self.parent.reset_keys[0] if self.parent is not None and self.parent.reset_keys else "_reset"
        if self.parent is not None and len(self.parent.reset_keys) > 1:
            raise RuntimeError(f"VTMuseTransform supports one reset key, the env has {self.parent.reset_keys}")
        batch_shape = tensordict_reset.batch_size
        reset = _get_reset(reset_key, tensordict).reshape(-1)  # (B,)
        rows = reset.nonzero().squeeze(-1).to(self.task_id.device)  # (R,) envs that reset
        if self.batch_shape != batch_shape:
            if rows.numel() != reset.numel():
                raise RuntimeError(f"VTMuseTransform: the first reset (or the first after the batch shape changed to "
                                   f"{tuple(batch_shape)}) must reset every env, found the reset mask {reset.tolist()}")
            self.batch_shape = batch_shape
            self.visual_history = self.tactile_history = None
        if rows.numel():
            frames = [x[rows] for x in self._frames(tensordict_reset)]  # only the envs that reset
            v, h = self._encode_frames(frames)  # (R, D) each
            if self.visual_history is None:
                shape = (reset.numel(), self.history_length, v.shape[-1])  # (B, N, D)
                self.visual_history = v.new_zeros(shape)
                self.tactile_history = h.new_zeros(shape)
                self.steps = torch.zeros(reset.numel(), dtype=torch.int64, device=rows.device)  # (B,)
            self.steps[rows] = 0  # the first frame goes to slot 0; the window rule repeats it before the start
            self.visual_history[rows, 0] = v
            self.tactile_history[rows, 0] = h
        if self.visual_history is None:
            raise RuntimeError("VTMuseTransform: reset the env before stepping it")
        return self._features()  # (B, Z)

    def _reset_on_native_autoreset(self, tensordict: TensorDictBase,
                                   tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._reset(tensordict, tensordict_reset)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        """A step: encodes each env's new frame once, pushes its tokens, writes the features."""
        if self.visual_history is None or next_tensordict.batch_size != self.batch_shape:
            raise RuntimeError(f"VTMuseTransform: no history for batch shape {tuple(next_tensordict.batch_size)}; "
                               f"reset the env before stepping it")
        with torch.inference_mode():
            v, h = self._encode_frames(self._frames(next_tensordict))  # (B, D) each
            self.steps += 1
            envs, slots = torch.arange(len(self.steps), device=self.steps.device), self.steps % self.history_length
            self.visual_history[envs, slots] = v
            self.tactile_history[envs, slots] = h
            features = self._features()  # (B, Z)
        return self._write(next_tensordict, features.clone())

    # --- outside an env: trajectories -----------------------------------------------------------------

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Features of recorded trajectories (a rollout, or trajectories sampled from a replay buffer), equal
        to what the env path writes on the same steps: the steps are replayed through the env path (``_reset``,
        ``_call``) of a fresh history, so the two agree bit for bit.

        ``tensordict`` (*batch, T): the time dim is the one named "time", else the last. Each row's first step
        starts an episode, and so does every step after a ``("next", "done")`` (those rows reset alone, as in a
        collector). Writes ``out_key`` and, when the ``("next", ...)`` frames are there, ``("next", out_key)``;
        then, as in a rollout, a step's frames are the previous step's next frames unless an episode starts.
        """
        if not tensordict.batch_dims:
            raise ValueError("VTMuseTransform.forward: expected a trajectory with a time dim, found batch size []; "
                             "unsqueeze a lone step to (1,) to treat it as an episode's first step")
        names = tensordict.names
        tdim = names.index("time") if "time" in names else tensordict.batch_dims - 1
        td = tensordict.transpose(tdim, -1) if tdim != tensordict.batch_dims - 1 else tensordict
        batch = td.batch_size
        td = td.reshape(-1, batch[-1])  # (R, T)
        R, T = td.batch_size
        done = td.get(("next", "done"), None)
        start = torch.zeros(R, T, dtype=torch.bool, device=td.device)  # (R, T) first steps of episodes
        start[:, 0] = True
        if done is not None:
            start[:, 1:] = done.reshape(R, T, -1).any(-1)[:, :-1]
        next_frames = all(("next", key) in td.keys(True, True) for key in self.in_keys)
        out_key = self.out_keys[0]
        keys = dict(zip(("rgb_key", "tactile_left_key", "tactile_right_key"), self.in_keys), out_key=out_key)
        replay = VTMuseTransform(self.encoder, self._task_ids(torch.Size(batch[:-1])), **keys,  # (R,) task ids
                                 amp=self.amp)
        root, nxt = [], []
        for i in range(T):
            step = td[:, i].select(*self.in_keys)  # (R,)
            if i:  # every row steps on; then the rows that start an episode reset
                features = nxt[-1] if next_frames else replay._call(step).get(out_key)  # (R, Z)
            if start[:, i].any():
                features = replay._reset(TensorDict({"_reset": start[:, i, None]}, batch_size=[R]), step).get(out_key)
            root.append(features)
            if next_frames:
                nxt.append(replay._call(td[:, i].get("next").select(*self.in_keys)).get(out_key))  # (R, Z)
        td.set(out_key, torch.stack(root, dim=1))  # (R, T, Z)
        if next_frames:
            td.set(("next", out_key), torch.stack(nxt, dim=1))  # (R, T, Z)
        td = td.reshape(batch)
        td = td.transpose(tdim, -1) if tdim != tensordict.batch_dims - 1 else td
        tensordict.set(out_key, td.get(out_key))
        if next_frames:
            tensordict.set(("next", out_key), td.get(("next", out_key)))
        return tensordict
