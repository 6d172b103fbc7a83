"""Learning curves and verdicts, from per-episode files only."""

import json

import pytest

from vtrl.comparison import evaluation_curve, plot_curves, training_curve, verdicts
from vtrl.report import summarize


def _result(task, successes, frames=None):
    seeds = list(range(100_000, 100_000 + len(successes)))
    record = {"task": task, "method": "p", "seeds": seeds,
              "episodes": [{"seed": s, "success": bool(x), "ret": float(x), "length": 10} for s, x in zip(seeds, successes)]}
    if frames is not None:
        record["frames"] = frames
    return record


def test_evaluation_curve_reads_one_point_per_file_in_frame_order(tmp_path):
    (tmp_path / "evals").mkdir()
    for frames, successes in ((2048, [1, 1, 0, 1]), (0, [0, 0, 1, 0]), (1024, [1, 0, 1, 0])):
        (tmp_path / "evals" / f"frames_{frames:08d}.json").write_text(json.dumps(_result("T", successes, frames)))
    curve = evaluation_curve(tmp_path)
    assert [p["frames"] for p in curve] == [0, 1024, 2048]
    assert [p["rate"] for p in curve] == [0.25, 0.5, 0.75]
    assert all(p["ci_low"] <= p["rate"] <= p["ci_high"] and p["episodes"] == 4 for p in curve)
    with pytest.raises(FileNotFoundError, match="recipes/rl.py"):
        evaluation_curve(tmp_path / "nothing")


def test_training_curve_bins_episodes_by_frames(tmp_path):
    path = tmp_path / "episodes.csv"
    path.write_text("frames,success,return,length\n100,0,0,120\n100,1,1,50\n200,1,1,40\n300,0,0,120\n")
    assert training_curve(path, 200) == [{"frames": 200, "rate": 2 / 3, "episodes": 3},
                                         {"frames": 400, "rate": 0.0, "episodes": 1}]
    png = plot_curves({"a": training_curve(path, 200)}, tmp_path / "c.png", levels={"bc": 0.5})
    assert png.stat().st_size > 0


def test_verdicts_claim_a_difference_only_when_the_interval_excludes_zero():
    n = 60
    results = [
        {**_result("Better", [1] * n), "file": "a"}, {**_result("Better", [0] * (n // 2) + [1] * (n // 2)), "file": "b"},
        {**_result("Same", [1, 0] * (n // 2)), "file": "c"}, {**_result("Same", [0, 1] * (n // 2)), "file": "d"},
    ]
    summary = summarize(results, lambda r: "tuned" if r["file"] in "ac" else "bc", reference="bc")
    lines = dict(line.split(": ", 1) for line in verdicts(summary, "tuned", "bc"))
    assert lines["Better"].startswith("tuned beats bc (+50 points")
    assert lines["Same"].startswith("tuned does not beat bc")
    with pytest.raises(KeyError, match="not other vs bc"):
        verdicts(summary, "other", "bc")
