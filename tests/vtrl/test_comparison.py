"""Learning curves and verdicts, from per-episode files only."""

import json

import pytest

from vtrl.comparison import budget_notes, evaluation_curve, plot_curves, training_curve, validation_trend, verdicts
from vtrl.report import summarize

from .test_report import assert_interval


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
    for point, successes in zip(curve, ([0, 0, 1, 0], [1, 0, 1, 0], [1, 1, 0, 1])):
        assert point["episodes"] == 4
        assert_interval(point, successes, tol=1 / 4 + 1e-6)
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
    # "Unsure": tuned wins 6 seeds, loses 3 of 60: +5 points, an interval from below 0 to above it.
    unsure_bc = [0] * 6 + [1] * 3 + [1, 0] * 25 + [0]
    unsure_tuned = [1] * 6 + [0] * 3 + [1, 0] * 25 + [0]
    results = [
        {**_result("Better", [1] * n), "file": "a"}, {**_result("Better", [0] * (n // 2) + [1] * (n // 2)), "file": "b"},
        {**_result("Same", [1, 0] * (n // 2)), "file": "c"}, {**_result("Same", [0, 1] * (n // 2)), "file": "d"},
        {**_result("Unsure", unsure_tuned), "file": "e"}, {**_result("Unsure", unsure_bc), "file": "f"},
        {**_result("Worse", [0] * n), "file": "g"}, {**_result("Worse", [1] * (n // 2) + [0] * (n // 2)), "file": "h"},
    ]
    summary = summarize(results, lambda r: "tuned" if r["file"] in "aceg" else "bc", reference="bc")
    unsure = summary["comparisons"]["tuned vs bc"]["Unsure"]
    assert unsure["estimate"] == pytest.approx(0.05) and unsure["ci_low"] < 0 < unsure["ci_high"]
    assert_interval(unsure, [a - b for a, b in zip(unsure_tuned, unsure_bc)], tol=1 / n + 1e-6)
    lines = dict(line.split(": ", 1) for line in verdicts(summary, "tuned", "bc"))
    assert lines["Better"].startswith("tuned beats bc (+50 points")
    assert lines["Same"].startswith("tuned does not beat bc")
    assert lines["Unsure"] == (f"tuned does not beat bc on these initial conditions (+5 points "
                               f"[{100 * unsure['ci_low']:+.0f}, {100 * unsure['ci_high']:+.0f}], P(improvement) = "
                               f"{unsure['probability_of_improvement']:.2f}); the interval includes no change.")
    assert lines["Worse"].startswith("tuned is worse than bc (-50 points")
    with pytest.raises(KeyError, match="not other vs bc"):
        verdicts(summary, "other", "bc")


def test_budget_notes_read_the_validation_curves_and_the_episode_count(tmp_path):
    falling, flat = tmp_path / "falling.csv", tmp_path / "flat.csv"
    falling.write_text("100,1.0\n200,0.8\n300,0.7\n400,0.6\n500,0.5\n")  # the last quarter: 0.6 at 400 -> 0.5
    flat.write_text("100,1.0\n200,0.6\n300,0.5\n400,0.5\n500,0.499\n")
    trend = validation_trend(falling)
    assert (trend["first"], trend["last"], trend["first_step"], trend["last_step"]) == (1.0, 0.5, 100, 500)
    assert trend["tail_fall"] == pytest.approx((0.6 - 0.5) / 0.6)
    assert validation_trend(flat)["tail_fall"] == pytest.approx(0.001 / 0.5)
    assert validation_trend(tmp_path / "missing.csv") is None

    lines = budget_notes({"A": falling, "B": flat, "C": tmp_path / "missing.csv"}, episodes=100)
    assert lines[0].startswith("- With 100 initial conditions a success rate near 50 % is known to about ±10 points")
    assert "- A: held-out L1 1.000 at step 100 -> 0.500 at step 500, 16.7 % lower" in lines[1] and "still falling" in lines[1]
    assert "0.2 % lower" in lines[2] and "levelling off" in lines[2]
    assert lines[3].startswith("- C: no validation curve of two or more points")
    (tmp_path / "one.csv").write_text("100,1.0\n")
    assert validation_trend(tmp_path / "one.csv") is None
