"""``run.json``: one typed record, an exact round trip, clear refusals of what it does not describe."""

import json

import pytest

from vtrl.run_info import RunInfo


def test_round_trip_is_exact(tmp_path):
    info = RunInfo(stage="rl", seed=3, settings={"lr": 3e-4, "hidden_sizes": (64, 64), "total_frames": 512},
                   task="LiftBottle", variant="act-vt-muse", data="/d", encoder="/e", policy="/p",
                   env={"image_size": 16, "tactile_shape": (8, 8)}, frames=256, derived={"rows": 9}, resumed_at=128)
    assert info.settings["hidden_sizes"] == [64, 64] and info.env["tactile_shape"] == [8, 8]  # their JSON form
    path = info.write(tmp_path)
    assert path == tmp_path / "run.json" and sorted(p.name for p in tmp_path.iterdir()) == ["run.json"]
    assert RunInfo.read(tmp_path) == info
    assert set(json.loads(path.read_text())) == set(RunInfo.__dataclass_fields__)  # every field, always


def test_method_names_the_report_row():
    assert RunInfo(stage="bc", seed=0, settings={}, variant="act-vision").method == "act-vision"
    assert RunInfo(stage="rl", seed=0, settings={}, variant="act-vt-muse").method == "act-vt-muse+residual-ppo"
    assert RunInfo(stage="sb3", seed=0, settings={}).method == "sb3-ppo"


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(policy_kind="act"), r"unknown fields \['policy_kind'\] and lacking \[\]"),
    (lambda d: d.pop("env"), r"unknown fields \[\] and lacking \['env'\]"),
    (lambda d: d.update(stage="finetune"), r"stage: expected one of \('stage1', 'stage2', 'bc', 'rl', 'sb3'\), "
                                           r"found 'finetune'"),
])
def test_a_record_of_another_schema_is_refused(tmp_path, change, message):
    document = json.loads(RunInfo(stage="bc", seed=0, settings={}).write(tmp_path).read_text())
    change(document)
    (tmp_path / "run.json").write_text(json.dumps(document))
    with pytest.raises(ValueError, match=message):
        RunInfo.read(tmp_path)


def test_missing_corrupted_and_invalid_records(tmp_path):
    with pytest.raises(FileNotFoundError, match="run.json is missing: expected a run folder or a policy folder"):
        RunInfo.read(tmp_path)
    (tmp_path / "run.json").write_text("{")
    with pytest.raises(ValueError, match="corrupted"):
        RunInfo.read(tmp_path)
    with pytest.raises(ValueError, match=r"\['camera_fov'\] are not envs.EnvConfig fields"):
        RunInfo(stage="bc", seed=0, settings={}, env={"camera_fov": 45})
    with pytest.raises(TypeError, match="settings must be JSON-ready"):
        RunInfo(stage="bc", seed=0, settings={"schedule": lambda step: 0.1})
