"""Probe what each feature carries of a task's hidden variables, counterfactually, by time since contact.

    python -m recipes.probe --task LiftBottle --encoder runs/main/encoder/stage2 \
        --policy runs/main/LiftBottle/bc/act-visuotactile --out runs/probe/LiftBottle

1. Records ``--episodes`` action sequences: the scripted expert's executed actions from reset seeds
   ``seed`` .. ``seed + episodes - 1`` (``vtrl.data.counterfactual``).
2. Replays each under ``--replays`` draws of the hidden variables from the task's ``hidden_space`` (sequence i's
   draws seeded with ``seed + i``), same reset seed, so that only the hidden variables differ.
3. Computes the features of every step (``vtrl.probe_features``): camera, proprio history, raw tactile (and
   ``--extras``), the VT-MUSE feature with ``--encoder`` (and ``vt_muse-<name>`` of each ``--ablation-encoders``
   entry), act-visuotactile's tactile tokens with ``--policy``.
4. Per feature, hidden variable and bin of steps since first contact: a ridge probe fitted on the replays of
   the first ``episodes - heldout`` sequences, scored on those of the last ``--heldout`` (``vtrl.probes``).

Writes in ``--out``: ``episodes.json`` (every replay: its sequence, reset seed, hidden values, length, first
contact; the settings and seeds), ``probes/<feature>.json`` (each held-out episode's score per variable and
bin) and, computed from those files only, ``probes.md``, ``probes.json`` and ``probes_<task>.png``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from itertools import groupby
from pathlib import Path
from typing import Literal

import torch

import envs
from encoders.atomic import write_atomic
from vtrl.data.counterfactual import counterfactual_replays, record_sequences
from vtrl.probe_features import EXTRAS, FeatureConfig, ProbeFeatures
from vtrl.probes import ALPHAS, EDGES, ProbeRows, load_probes, probe_feature, summarize_probes, write_probe_report
from vtrl.run_lock import locks_out
from vtrl.training.cli import DeviceArgs, parse_args, torch_device


@dataclass(kw_only=True)
class Args(DeviceArgs):
    """What to probe, on how many counterfactual replays."""

    task: str
    """The task (a registered name with a scripted expert and hidden variables, ``envs.TASKS``)."""
    out: str
    """Run folder of the probes."""
    encoder: str | None = None
    """VT-MUSE encoder checkpoint or run folder: probes its feature (None: not probed)."""
    ablation_encoders: dict[str, str] = field(default_factory=dict)
    """Further encoders, name -> checkpoint or run folder (e.g. each ablation's, "Stage I only" among them),
    each probed as feature ``vt_muse-<name>``."""
    policy: str | None = None
    """act-visuotactile policy or BC run folder: probes its tactile tokens (None: not probed)."""
    episodes: int = 8
    """Action sequences recorded (reset seeds ``seed`` ..)."""
    replays: int = 6
    """Hidden-value draws each sequence is replayed under."""
    heldout: int = 3
    """Sequences whose replays are the held-out episodes (the last ones)."""
    seed: int = 0
    """First reset seed of the sequences; sequence i's hidden draws are seeded with ``seed + i``."""
    noise: float = 0.1
    """The expert's action noise while recording (the collection default)."""
    image_size: int = 64
    """Side of the camera image (the encoder's and the policy's)."""
    tactile_shape: tuple[int, int] = envs.EnvConfig.tactile_shape
    """(rows, cols) of the tactile images (the encoder's and the policy's)."""
    camera_size: int = FeatureConfig.camera_size
    """Side of the area-averaged camera image probed."""
    tactile_pool: int = FeatureConfig.tactile_pool
    """Area-averaging factor of the raw tactile images probed."""
    proprio_history: int = FeatureConfig.proprio_history
    """Steps of proprio per probed row."""
    extras: list[Literal[EXTRAS]] = field(default_factory=list)
    """Raw tactile maps probed besides the images: tactile_depth, tactile_shear."""
    bins: list[int] = field(default_factory=lambda: list(EDGES))
    """Edges of the bins of steps since first contact, from 0 (a bin "before contact" comes first)."""
    folds: int = 3
    """Folds of the grouped cross-validation that chooses each probe's ridge penalty."""
    threads: int | None = 1
    """Torch threads."""

    def __post_init__(self):
        if not 1 <= self.heldout <= self.episodes - 2:
            raise ValueError(f"heldout must leave >= 2 training sequences (the cross-validation's groups) and be >= 1, "
                             f"found heldout={self.heldout} of episodes={self.episodes}")
        if self.replays < 1:
            raise ValueError(f"replays must be >= 1, found {self.replays}")


@locks_out
def main(args: Args) -> Path:
    device = torch_device(args)
    out = Path(args.out)
    task = envs.resolve_task(args.task)
    encoders = {**({"vt_muse": args.encoder} if args.encoder else {}),
                **{f"vt_muse-{name}": path for name, path in args.ablation_encoders.items()}}
    features = ProbeFeatures(FeatureConfig(args.camera_size, args.tactile_pool, args.proprio_history,
                                           tuple(args.extras)), task.name, encoders, args.policy, device)
    env = envs.make_env(task, image_size=args.image_size, tactile_shape=tuple(args.tactile_shape))
    hidden_space = getattr(env.unwrapped, "hidden_space", None)
    if hidden_space is None or not len(hidden_space.spaces):  # e.g. a registered task that declares none
        print(f"{task.name} declares no hidden variables (hidden_space): nothing to probe")
        return write_atomic(out / "probes.md", f"# Probes of the hidden variables\n\n{task.name} declares none.\n")
    settings = {k: v for k, v in asdict(args).items() if k not in ("out", "threads", "device", "amp", "tf32")}

    # ---------------------------------------------------------------- replays and their features
    sequences = record_sequences(env, [args.seed + i for i in range(args.episodes)], args.noise)
    replays, rows = [], {name: [] for name in features.names}
    for _, group in groupby(counterfactual_replays(env, sequences, args.replays, args.seed), key=lambda r: r.sequence):
        group = list(group)  # one sequence's replays: their features in one batch
        for replay, computed in zip(group, features([r.steps for r in group])):
            for name, x in computed.items():
                rows[name].append(x)  # (T + 1, D)
            replay.steps = {}  # the frames are not kept: their features are
        replays += group
    env.close()
    probe_rows = ProbeRows.of(replays)
    write_atomic(out / "episodes.json", json.dumps({"task": task.name, "settings": settings,
                                                     "episodes": probe_rows.episodes}, indent=1))

    # ---------------------------------------------------------------- one probe file per feature, then the table
    test = list(range(args.episodes - args.heldout, args.episodes))
    files = []
    for name, xs in rows.items():
        record = probe_feature(name, torch.cat(xs), probe_rows, hidden_space, test, tuple(args.bins), ALPHAS,
                               args.folds)
        files.append(write_atomic(out / "probes" / f"{name}.json",
                                  json.dumps({"task": task.name, "settings": settings, **record}, indent=1)))
        print(f"{task.name}: probed {name} ({record['dim']} dims)", flush=True)
    path = write_probe_report(summarize_probes(load_probes(files)), out)
    print(f"probes: {path}")
    return path


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
