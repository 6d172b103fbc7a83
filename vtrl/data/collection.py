"""Collecting scripted-expert demonstrations in worker processes, crash-safe and resumable.

Each episode is a pure function of (task, seed, settings), run in a worker process
(``envs.episode.record_expert_episode``, which needs no torch); its file is written atomically to
a staging folder ``<out>.staging/<task>/<seed>.npz`` as soon as it comes back. A killed collection
therefore loses only the episodes in flight, and rerunning the same command skips the episodes
already on disk. Which episodes make the dataset depends only on per-seed outcomes: per task, the
first ``episodes`` seeds from ``seed`` whose episode succeeded (or all seeds, with
``keep_failures``), so a resumed run yields exactly the dataset of an uninterrupted one. When all
tasks are done the dataset is assembled and published atomically at ``out``, and the staging
folder is removed.
"""

from __future__ import annotations

import json
import shutil
import zipfile
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

import envs
from encoders.atomic import write_atomic
from envs.episode import record_expert_episode
from vtrl.data.episode_file import EpisodeFileError, write_episode
from vtrl.worker_process import worker_pool


@dataclass(kw_only=True)
class CollectConfig:
    """What to collect; everything that changes the episodes is part of the staging identity (the
    collection recipe's ``Args``)."""

    episodes: int
    """Episodes per task in the dataset (successful ones unless ``keep_failures``)."""
    out: str
    """Dataset folder to publish."""
    tasks: list[str] = field(default_factory=lambda: list(envs.registry.BUILTIN_TASKS))
    """Task names (``envs.TASKS`` keys of tasks with a scripted expert), e.g. LiftBottle InsertHole."""
    seed: int = 0
    """First reset seed; seeds are tried in increasing order."""
    max_seeds: int | None = None
    """Seeds tried per task at most (default 2 x episodes + 20) before giving up."""
    image_size: int = 64
    """Side of the ``rgb`` image."""
    tactile_shape: tuple[int, int] = envs.EnvConfig.tactile_shape
    """(rows, cols) of the tactile images and maps (the suite's default, ``envs.EnvConfig``)."""
    noise: float = 0.1
    """Expert action noise, executed but not recorded (its generator is seeded with the episode's seed):
    ``action`` is the expert's choice before it (DART; ``envs.record_expert_episode``)."""
    keep_failures: bool = False
    """Keep failed episodes in the dataset (they are always counted in the metadata)."""
    workers: int = 2
    """Worker processes (episodes run in parallel)."""
    bc_per_task: int = 50
    """Size of the behaviour-cloning split per task (the first successful episodes)."""
    heldout_per_task: int = 10
    """Size of the held-out split per task (the last of the other episodes)."""
    env_overrides: dict = field(default_factory=dict)
    """Further ``EnvConfig`` fields for every task."""

    def __post_init__(self):
        unknown = sorted(set(self.tasks) - {name for name, task in envs.TASKS.items() if task.expert})
        if unknown or not self.tasks:
            raise ValueError(f"unknown tasks {unknown or self.tasks}: collection runs scripted experts; choose from the "
                             f"tasks that have one, {sorted(t.name for t in envs.TASKS.values() if t.expert)} "
                             f"(envs.register_task(name, env_id, expert=...) adds one)")
        if self.episodes < 1 or self.workers < 1:
            raise ValueError(f"episodes and workers must be >= 1, got episodes={self.episodes}, workers={self.workers}")
        self.tactile_shape = tuple(int(v) for v in self.tactile_shape)
        if self.max_seeds is None:
            self.max_seeds = 2 * self.episodes + 20

    def identity(self) -> dict:
        """The settings that decide the content of each episode and of the dataset."""
        d = asdict(self)
        d["tactile_shape"] = list(self.tactile_shape)
        for key in ("out", "workers", "max_seeds"):
            d.pop(key)
        return d

    def env_kwargs(self) -> dict:
        return {"image_size": self.image_size, "tactile_shape": self.tactile_shape, **self.env_overrides}


# --------------------------------------------------------------------------- main side
def collect(cfg: CollectConfig, progress: bool = True) -> Path:
    """Collect (or resume collecting) and publish the dataset; returns its path."""
    out = Path(cfg.out)
    if out.exists():
        meta = json.loads((out / "meta.json").read_text()) if (out / "meta.json").is_file() else {}
        if meta.get("collect") == cfg.identity():
            return out  # already complete: rerunning is a no-op
        raise FileExistsError(f"{out} exists and was not made by these settings; choose another --out or delete it")
    staging = out.with_name(out.name + ".staging")
    _check_staging(staging, cfg)
    outcomes = {task: _scan(staging / task) for task in cfg.tasks}  # seed -> (success, length)

    bar = tqdm(total=cfg.episodes * len(cfg.tasks), disable=not progress, desc="collect", unit="ep")
    next_seed = {task: cfg.seed for task in cfg.tasks}
    in_flight: dict = {}
    with worker_pool(cfg.workers) as pool:
        while True:
            bar.n = sum(min(len(_chosen(cfg, outcomes[t])[0]), cfg.episodes) for t in cfg.tasks)
            bar.refresh()
            for task in cfg.tasks:
                while len(in_flight) < 2 * cfg.workers and _needs_more(cfg, task, outcomes[task], next_seed[task], in_flight):
                    seed = next_seed[task]
                    next_seed[task] += 1
                    if seed in outcomes[task]:
                        continue
                    # the Task itself: a spawned worker knows none of this process's register_task calls
                    fut = pool.submit(record_expert_episode, envs.TASKS[task], seed, cfg.env_kwargs(), cfg.noise)
                    in_flight[fut] = (task, seed)
            if not in_flight:
                break
            done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
            for fut in done:
                task, seed = in_flight.pop(fut)
                steps, hidden = fut.result()
                write_episode(staging / task / f"{seed:07d}.npz", steps, task, seed, hidden)
                outcomes[task][seed] = (bool(steps["success"][-1]), len(steps["action"]))
    bar.close()

    files, failures, seeds = [], {}, {}
    for task in cfg.tasks:
        chosen, failed = _chosen(cfg, outcomes[task])
        if len(chosen) < cfg.episodes:
            raise RuntimeError(
                f"{task}: only {len(chosen)} usable episodes in {cfg.max_seeds} seeds (expert failures: {failed}); "
                "raise --max-seeds or pass --keep-failures"
            )
        chosen = chosen[: cfg.episodes]
        files += [staging / task / f"{s:07d}.npz" for s in chosen]
        failures[task] = sum(1 for s in failed if s <= chosen[-1])
        seeds[task] = chosen
    from vtrl.data.dataset import build_dataset  # here, not at the top: workers re-import this module

    meta = {
        "collect": cfg.identity(),
        "env_ids": {t: envs.TASKS[t].env_id for t in cfg.tasks},
        "env_config": {t: envs.EnvConfig(**cfg.env_kwargs()).to_dict() for t in cfg.tasks},
        "expert": {"noise": cfg.noise, "seeded_with": "episode seed"},
        "failures": failures,
        "seeds": seeds,
    }
    build_dataset(files, out, cfg.tasks, meta, cfg.bc_per_task, cfg.heldout_per_task)
    shutil.rmtree(staging)
    return out


def _check_staging(staging: Path, cfg: CollectConfig) -> None:
    ident = staging / "collect.json"
    if staging.exists():
        found = json.loads(ident.read_text()) if ident.is_file() else None
        if found != cfg.identity():
            raise RuntimeError(
                f"{staging} holds an unfinished collection made with other settings:\n  found    {found}\n"
                f"  expected {cfg.identity()}\nrerun with the same settings, or delete {staging}"
            )
    for task in cfg.tasks:
        (staging / task).mkdir(parents=True, exist_ok=True)
    write_atomic(ident, json.dumps(cfg.identity(), indent=1))


def _scan(folder: Path) -> dict[int, tuple[bool, int]]:
    """Outcomes of the episodes already on disk (partial files from a kill are ignored)."""
    outcomes = {}
    for path in sorted(folder.glob("*.npz")):
        try:
            with np.load(path, allow_pickle=False) as f:
                success = f["success"]
            outcomes[int(path.stem)] = (bool(success[-1]), len(success))
        except (OSError, ValueError, KeyError, EpisodeFileError, zipfile.BadZipFile):
            path.unlink()  # unreadable (a truncated file is not a zip archive): run it again
    for partial in folder.glob(".*.partial-*"):  # what a kill left mid-write (encoders.atomic.write_atomic)
        shutil.rmtree(partial, ignore_errors=True)
    return outcomes


def _chosen(cfg: CollectConfig, outcomes: dict) -> tuple[list[int], list[int]]:
    """Seeds of the usable episodes in the completed prefix of seeds, and of the failures there."""
    chosen, failed = [], []
    seed = cfg.seed
    while seed in outcomes:
        success = outcomes[seed][0]
        if success or cfg.keep_failures:
            chosen.append(seed)
        if not success:
            failed.append(seed)
        seed += 1
    return chosen, failed


def _needs_more(cfg, task, outcomes, next_seed, in_flight) -> bool:
    """Whether to start another seed of ``task``: the usable episodes done or running fall short."""
    if next_seed >= cfg.seed + cfg.max_seeds:
        return False
    usable = sum(1 for seed, (success, _) in outcomes.items() if seed < next_seed and (success or cfg.keep_failures))
    pending = sum(1 for t, _ in in_flight.values() if t == task)
    return usable + pending < cfg.episodes
