"""Fault: the pipeline killed (SIGKILL) in the middle of a stage, then the same command again. The finished
stages are skipped, the killed one resumes inside itself from its last checkpoint (BC: bit for bit the run it
would have been, as ``recipes/bc.py`` resumes), and the later ones run once."""

import dataclasses
import json
import sys

import pytest

from recipes import bc, pipeline
from vtrl.run_info import RunInfo

from ..rl.kill import kill_after
from .conftest import tiny_bc_inputs
from .pipeline_stages import calls, pipeline_args, stand_in

STEPS = 40


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_killed_stage_resumes_inside_itself_and_the_finished_ones_are_skipped(tmp_path, monkeypatch, capsys):
    data, preset = tiny_bc_inputs(tmp_path, STEPS)  # a checkpoint every 2 steps
    out = tmp_path / "main"
    stage = out / "InsertHole" / "bc" / "act-vision"
    command = [sys.executable, "-m", "tests.faults.pipeline_stages", str(data), str(preset), str(out)]
    at_kill = kill_after(command, stage, 4, timeout=500, counter="step")  # a loaded machine imports slowly
    assert 4 <= at_kill["step"] < STEPS
    assert calls(out) == ["collect", "pretrain", "pretrain"]
    assert sorted(p.stem for p in (out / "stages").glob("*.json")) == ["collect", "stage1", "stage2"]

    stand_in(monkeypatch.setattr, data, out)
    bc_main, bc_args = bc.main, []
    monkeypatch.setattr(bc, "main", lambda args: bc_args.append(args) or bc_main(args))
    pipeline.main(pipeline_args(preset, out))  # the same command again
    printed = capsys.readouterr().out
    assert all(f"== {name}: done before, skipped" in printed for name in ("collect", "stage1", "stage2"))
    assert calls(out) == ["collect", "pretrain", "pretrain", "probe", "rl", "sb3", "compare"]
    assert len(list((out / "stages").glob("*.json"))) == 8
    assert RunInfo.read(stage).resumed_at == at_kill["step"]
    assert json.loads((stage / "checkpoint" / "trainer.json").read_text())["step"] == STEPS

    # Bit for bit the run without the kill: the checkpoint's files by their sha256 (run.json differs by
    # resumed_at and its date).
    (straight_args,) = bc_args
    bc_main(dataclasses.replace(straight_args, out=str(tmp_path / "straight")))
    resumed, straight = (json.loads((folder / "checkpoint" / "config.json").read_text())["files"]
                         for folder in (stage, tmp_path / "straight"))
    assert "optimizer.safetensors" in resumed and resumed.keys() == straight.keys()
    assert {k: v for k, v in resumed.items() if k != "run.json"} == {k: v for k, v in straight.items() if k != "run.json"}
