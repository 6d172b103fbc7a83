"""Fault: the pipeline rerun into the same --out with another preset. Each finished stage's marker records
the settings it ran with; a rerun that gives a finished stage other settings is refused before anything runs
or is written (``pipeline.json`` included), and one that changes only how stages run skips them."""

import json

import pytest

from recipes import bc, collect, compare, pipeline, pretrain, probe, rl, sb3_baseline

STAGES = ["collect", "stage1", "stage2", "bc-LiftBottle-act-vision", "probe-LiftBottle", "rl-LiftBottle", "sb3-LiftBottle", "compare"]


@pytest.fixture
def ran(monkeypatch):
    """The stages' recipes replaced by stubs that record the Args they were called with."""
    calls = []
    for module in (collect, pretrain, bc, probe, rl, sb3_baseline, compare):
        monkeypatch.setattr(module, "main", lambda args, m=module.__name__: calls.append((m, args)))
    return calls


def args(out, **overrides):
    values = {"out": str(out), "tasks": ["LiftBottle"], "variants": ["act-vision"], "bc_steps": 4, "stage1_steps": 2,
              "stage2_steps": 2, "threads": 1, **overrides}
    return pipeline.Args(**values)


def test_a_changed_preset_is_refused_before_anything_is_written(tmp_path, ran):
    pipeline.main(args(tmp_path))
    assert [m.split(".")[-1] for m, _ in ran] == ["collect", "pretrain", "pretrain", "bc", "probe", "rl",
                                                   "sb3_baseline", "compare"]
    assert sorted(p.stem for p in (tmp_path / "stages").glob("*.json")) == sorted(STAGES)
    marker = json.loads((tmp_path / "stages" / "bc-LiftBottle-act-vision.json").read_text())
    assert marker["args"]["steps"] == 4 and marker["args"]["task"] == "LiftBottle" and "threads" not in marker["args"]

    ran.clear()
    pipeline.main(args(tmp_path, threads=2, eval_workers=1))  # how the stages run: not what they compute
    assert ran == []
    recorded = (tmp_path / "pipeline.json").read_text()

    with pytest.raises(ValueError, match=r"stage bc-LiftBottle-act-vision .* ran with other settings.*'steps': \(8, 4\)"
                                         r".*pipeline.json holds them.*fresh --out"):
        pipeline.main(args(tmp_path, bc_steps=8))
    assert ran == [] and (tmp_path / "pipeline.json").read_text() == recorded
    with pytest.raises(ValueError, match=r"stage rl-LiftBottle .*'frames': \(4096, 20480\)"):
        pipeline.main(args(tmp_path, rl_frames=4096))
    assert ran == [] and (tmp_path / "pipeline.json").read_text() == recorded


def test_only_the_stages_after_a_deleted_marker_run_again(tmp_path, ran):
    pipeline.main(args(tmp_path))
    ran.clear()
    for name in ("sb3-LiftBottle", "compare"):
        (tmp_path / "stages" / f"{name}.json").unlink()
    pipeline.main(args(tmp_path, sb3_frames=512))  # sb3's marker is gone: its new budget is accepted
    assert [m.split(".")[-1] for m, _ in ran] == ["sb3_baseline", "compare"] and ran[0][1].frames == 512
    assert json.loads((tmp_path / "pipeline.json").read_text())["sb3_frames"] == 512


def test_a_marker_without_its_settings_is_refused(tmp_path, ran):
    (tmp_path / "stages").mkdir(parents=True)
    (tmp_path / "stages" / "collect.json").write_text(json.dumps({"seconds": 1.0}))  # an earlier vtrl's marker
    with pytest.raises(SystemExit, match=r"collect.json does not record the settings stage collect ran with.*delete "
                                         r"it and that stage's folder"):
        pipeline.main(args(tmp_path))
    assert ran == []
