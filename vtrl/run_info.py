"""``run.json``: what a run is, one typed record for every recipe stage.

A recipe writes it in its run folder (``<out>/run.json``) and beside every policy it saves (so that a policy
folder alone says what to evaluate it on); evaluation, comparison and the pipeline read it back. Every
field is there in every run (None where it does not apply); ``settings`` and ``derived`` hold the stage's
own values, their layout fixed by ``stage``:

| stage | written by | settings | derived |
|---|---|---|---|
| ``stage1``, ``stage2`` | recipes/pretrain.py | ``train`` (its ``Args``), ``vt_muse`` | rows, ... |
| ``bc`` | recipes/bc.py | its ``Args`` | ``bc_episodes``, ``bc_rows`` |
| ``rl`` | recipes/rl.py | its Args (``Args.settings()``), and ``total_frames`` (the budget) | |
| ``sb3`` | recipes/sb3_baseline.py | its Args (``Args.settings()``) | |
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import envs
from encoders.atomic import write_atomic

RUN_FILE = "run.json"
STAGES = ("stage1", "stage2", "bc", "rl", "sb3")


@dataclass
class RunInfo:
    """One run of a recipe stage (see the module docstring for the stage-specific layouts)."""

    stage: str
    """Which stage wrote it (``STAGES``)."""
    seed: int
    settings: dict[str, Any]
    """The stage's training settings."""
    task: str | None = None
    """The task trained on (None: pretraining, which trains on every task of its dataset)."""
    variant: str | None = None
    """The ACT variant (bc; rl: the base policy's)."""
    data: str | None = None
    """The dataset folder (absolute)."""
    encoder: str | None = None
    """The VT-MUSE checkpoint whose feature the policy reads (absolute; stage2: the Stage I it starts from)."""
    policy: str | None = None
    """The policy checkpoint the run starts from (rl: the BC policy it refines; absolute)."""
    env: dict[str, Any] = field(default_factory=dict)
    """``envs.EnvConfig`` fields the policy was trained with (at least the observation sizes ``image_size``
    and ``tactile_shape``); evaluation builds its envs with them."""
    frames: int | None = None
    """Environment steps the policy beside this record was trained for (rl and sb3 policies)."""
    derived: dict[str, Any] = field(default_factory=dict)
    """Values computed from the settings and the data, once."""
    resumed_at: int = 0
    """The step (rl: frames) this invocation started from: 0 unless it resumed after a kill."""
    created: str = field(default_factory=lambda: time.strftime("%Y-%m-%dT%H:%M:%S%z"))

    def __post_init__(self):
        if self.stage not in STAGES:
            raise ValueError(f"RunInfo.stage: expected one of {STAGES}, found {self.stage!r}")
        unknown = sorted(set(self.env) - {f.name for f in dataclasses.fields(envs.EnvConfig)})
        if unknown:
            raise ValueError(f"RunInfo.env: {unknown} are not envs.EnvConfig fields; pass only the env settings "
                             f"the policy was trained with")
        for name in ("settings", "env", "derived"):  # their JSON form, so that a round trip is exact
            try:
                setattr(self, name, json.loads(json.dumps(getattr(self, name))))
            except TypeError as err:
                raise TypeError(f"RunInfo.{name} must be JSON-ready (numbers, strings, lists, dicts): {err}") from None

    @property
    def method(self) -> str:
        """The name of the policy's method in reports: its variant, "<variant>+residual-ppo" or "sb3-ppo"."""
        return {"bc": self.variant, "rl": f"{self.variant}+residual-ppo", "sb3": "sb3-ppo"}.get(self.stage, self.stage)

    def write(self, folder: str | Path) -> Path:
        """Write ``<folder>/run.json`` atomically."""
        return write_atomic(Path(folder) / RUN_FILE, json.dumps(dataclasses.asdict(self), indent=1) + "\n")

    @classmethod
    def read(cls, folder: str | Path) -> RunInfo:
        """The record in ``<folder>/run.json`` (a run folder, or a policy folder a recipe saved)."""
        path = Path(folder) / RUN_FILE
        if not path.is_file():
            raise FileNotFoundError(f"{path} is missing: expected a run folder or a policy folder written by a "
                                    f"recipe (recipes/bc.py, rl.py, sb3_baseline.py, pretrain.py); pass one of those")
        try:
            values = json.loads(path.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ValueError(f"{path} is corrupted (not valid JSON: {err}); rerun the recipe that wrote it") from None
        names = {f.name for f in dataclasses.fields(cls)}  # the writer writes every one
        found = set(values) if isinstance(values, dict) else set()
        unknown, missing = sorted(found - names), sorted(names - found)
        if unknown or missing:
            raise ValueError(f"{path}: expected the RunInfo fields {sorted(names)}, found unknown fields {unknown} "
                             f"and lacking {missing}: it was written by another version of vtrl; rerun the recipe "
                             f"that wrote it")
        return cls(**values)
