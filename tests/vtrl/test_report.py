"""Report numbers equal those recomputed from the per-episode files; unpaired results are refused."""

import json

import numpy as np
import pytest

from vtrl.evaluation import write_result
from vtrl.report import load_results, summarize, write_report

SEEDS = list(range(100, 120))


def result(tmp_path, name, task, successes, seeds=SEEDS):
    record = {"task": task, "method": name, "seeds": seeds,
              "episodes": [{"seed": s, "success": bool(x), "ret": float(x), "length": 10} for s, x in zip(seeds, successes)]}
    return write_result(record, tmp_path / f"{name}_{task}.json")


@pytest.fixture
def files(tmp_path):
    rng = np.random.default_rng(0)
    outcomes = {(m, t): rng.random(len(SEEDS)) < p for (m, p) in (("a", 0.3), ("b", 0.7)) for t in ("T1", "T2")}
    return [result(tmp_path, m, t, x) for (m, t), x in outcomes.items()], outcomes


def test_numbers_are_recomputed_from_the_episodes(files, tmp_path):
    paths, outcomes = files
    summary = summarize(load_results(paths), lambda r: r["method"], reference="a")
    for (m, t), x in outcomes.items():
        cell = summary["methods"][m]["tasks"][t]
        assert cell["rate"] == pytest.approx(x.mean())
        assert cell["ci_low"] <= cell["rate"] <= cell["ci_high"] and cell["episodes"] == len(SEEDS)
    for m in ("a", "b"):
        avg = summary["methods"][m]["average"]
        assert avg["rate"] == pytest.approx(np.mean([outcomes[m, t].mean() for t in ("T1", "T2")]))
    for t in ("T1", "T2"):
        b, a = outcomes["b", t].astype(float), outcomes["a", t].astype(float)
        comp = summary["comparisons"]["b vs a"][t]
        assert comp["estimate"] == pytest.approx((b - a).mean())
        assert comp["probability_of_improvement"] == pytest.approx(((b > a) + 0.5 * (b == a)).mean())
    md = write_report(summary, tmp_path / "report")
    text = md.read_text()
    assert f"{100 * outcomes['b', 'T1'].mean():.0f} [" in text and "b vs a" in text
    assert json.loads((tmp_path / "report" / "results.json").read_text()) == json.loads(json.dumps(summary))
    assert (tmp_path / "report" / "success.png").stat().st_size > 0


def test_results_on_other_initial_conditions_are_refused(tmp_path):
    paths = [result(tmp_path, "a", "T1", [1] * 20), result(tmp_path, "b", "T1", [1] * 20, seeds=list(range(20)))]
    with pytest.raises(ValueError, match="same seeds"):
        summarize(load_results(paths), lambda r: r["method"])


def test_two_results_for_one_cell_are_refused(tmp_path):
    first = result(tmp_path, "a", "T1", [1] * 20)
    second = tmp_path / "copy.json"
    second.write_text(first.read_text())
    with pytest.raises(ValueError, match="two results"):
        summarize(load_results([first, second]), lambda r: r["method"])


def test_a_malformed_result_file_is_refused(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"task": "T1", "method": "a", "seeds": [1, 2], "episodes": [{"seed": 2, "success": True}]}))
    with pytest.raises(ValueError, match="seed list"):
        load_results([path])
    path.write_text(json.dumps({"task": "T1"}))
    with pytest.raises(ValueError, match="missing"):
        load_results([path])


def test_a_result_file_of_the_old_format_names_the_renamed_key(tmp_path):
    record = json.loads(result(tmp_path, "a", "T1", [1] * 20).read_text())
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"policy": record.pop("method"), **record}))
    with pytest.raises(ValueError, match="under the key 'method', found it under 'policy'.*rename that key"):
        load_results([old])
