"""Report numbers equal those recomputed from the per-episode files; unpaired results are refused."""

import json
import re

import numpy as np
import pytest

from vtrl.evaluation import write_result
from vtrl.report import load_results, summarize, write_report

SEEDS = list(range(100, 120))


def result(tmp_path, name, task, successes, seeds=SEEDS):
    record = {"task": task, "method": name, "seeds": seeds,
              "episodes": [{"seed": s, "success": bool(x), "ret": float(x), "length": 10} for s, x in zip(seeds, successes)]}
    return write_result(record, tmp_path / f"{name}_{task}.json")


def independent_interval(values, resamples: int = 20_000, seed: int = 1) -> tuple[float, float]:
    """The 95 % percentile-bootstrap interval of the mean of ``values`` (N,), by NumPy: the reference the
    report's TorchRL intervals (2,000 resamples, another generator) must match to within sampling noise."""
    values = np.asarray(values, dtype=float)
    index = np.random.default_rng(seed).integers(len(values), size=(resamples, len(values)))  # (R, N)
    low, high = np.quantile(values[index].mean(1), [0.025, 0.975])
    return float(low), float(high)


def assert_interval(cell: dict, values, tol: float) -> None:
    low, high = independent_interval(values)
    assert abs(cell["ci_low"] - low) <= tol and abs(cell["ci_high"] - high) <= tol, (cell, (low, high))


@pytest.fixture
def files(tmp_path):
    rng = np.random.default_rng(0)
    outcomes = {(m, t): rng.random(len(SEEDS)) < p for (m, p) in (("a", 0.3), ("b", 0.7)) for t in ("T1", "T2")}
    return [result(tmp_path, m, t, x) for (m, t), x in outcomes.items()], outcomes


def test_numbers_are_recomputed_from_the_episodes(files, tmp_path):
    paths, outcomes = files
    summary = summarize(load_results(paths), lambda r: r["method"], reference="a")
    n = len(SEEDS)
    for (m, t), x in outcomes.items():
        cell = summary["methods"][m]["tasks"][t]
        assert cell["rate"] == pytest.approx(x.mean()) and cell["episodes"] == n
        assert_interval(cell, x, tol=1 / n + 1e-6)  # rates of 20 episodes come in steps of 1/20 (float32)
        assert cell["ci_high"] - cell["ci_low"] > 0.2  # 20 episodes: a wide interval
    for m in ("a", "b"):
        avg = summary["methods"][m]["average"]
        per_seed = np.mean([outcomes[m, t] for t in ("T1", "T2")], axis=0)  # (N,): the seeds resampled jointly
        assert avg["rate"] == pytest.approx(per_seed.mean())
        assert_interval(avg, per_seed, tol=1 / (2 * n) + 0.01)
    for t in ("T1", "T2"):
        b, a = outcomes["b", t].astype(float), outcomes["a", t].astype(float)
        comp = summary["comparisons"]["b vs a"][t]
        assert comp["estimate"] == pytest.approx((b - a).mean())
        assert_interval(comp, b - a, tol=1 / n + 1e-6)
        assert comp["probability_of_improvement"] == pytest.approx(((b > a) + 0.5 * (b == a)).mean())
    md = write_report(summary, tmp_path / "report")
    rows = {line.split(" | ")[0].strip("| "): line.strip("| ").split(" | ")[1:]
            for line in md.read_text().splitlines() if line.startswith("| ")}
    assert rows["method"] == ["T1", "T2", "avg"]
    for m in ("a", "b"):
        cells = [summary["methods"][m]["tasks"][t] for t in ("T1", "T2")] + [summary["methods"][m]["average"]]
        assert rows[m] == [f"{100 * c['rate']:.0f} [{100 * c['ci_low']:.0f}, {100 * c['ci_high']:.0f}]" for c in cells]
    assert rows["b"][0].startswith(f"{100 * outcomes['b', 'T1'].mean():.0f} [")
    comparisons = [line.strip("| ").split(" | ") for line in md.read_text().splitlines() if line.startswith("| b vs a")]
    for (name, t, diff, p), task in zip(comparisons, ("T1", "T2"), strict=True):
        c = summary["comparisons"]["b vs a"][task]
        assert (t, p) == (task, f"{c['probability_of_improvement']:.2f}")
        assert diff == f"{100 * c['estimate']:+.0f} [{100 * c['ci_low']:+.0f}, {100 * c['ci_high']:+.0f}]"
    assert json.loads((tmp_path / "report" / "results.json").read_text()) == json.loads(json.dumps(summary))
    assert (tmp_path / "report" / "success.png").stat().st_size > 0


def test_tasks_keep_the_order_the_results_give_them(tmp_path):
    paths = [result(tmp_path, m, t, [1] * 20) for t in ("LiftBottle", "InsertHole") for m in ("a", "b")]
    summary = summarize(load_results(paths), lambda r: r["method"], reference="a")
    assert summary["tasks"] == list(summary["comparisons"]["b vs a"]) == ["LiftBottle", "InsertHole"]  # the paper's
    lines = write_report(summary, tmp_path / "report").read_text().splitlines()
    header = next(line for line in lines if line.startswith("| method"))
    assert header == "| method | LiftBottle | InsertHole | avg |"


def test_results_on_other_initial_conditions_or_two_for_one_cell_or_an_unknown_reference_are_refused(tmp_path):
    """Each refusal names the files (or the methods there are) and what to do."""
    first, other = result(tmp_path, "a", "T1", [1] * 20), result(tmp_path, "b", "T1", [1] * 20, seeds=list(range(20)))
    with pytest.raises(ValueError, match=f"^{re.escape(str(other))} was evaluated on other initial conditions than the "
                                         "other T1 results: evaluate every method on the same seeds$"):
        summarize(load_results([first, other]), lambda r: r["method"])
    second = tmp_path / "copy.json"
    second.write_text(first.read_text())
    with pytest.raises(ValueError, match=f"^two results for a on T1: {re.escape(str(first))} and "
                                         f"{re.escape(str(second))}; pass one result file per method and task$"):
        summarize(load_results([first, second]), lambda r: r["method"])
    with pytest.raises(ValueError, match=r"^reference method 'z' has no results; methods: \['a'\]: pass one of them "
                                         "as the reference$"):
        summarize(load_results([first]), lambda r: r["method"], reference="z")


def test_an_average_needs_every_task_at_one_episode_count_and_a_comparison_both_sides(tmp_path):
    """A method missing a task has no average (a dash in the report, as its missing cell) and is compared on the
    tasks both it and the reference evaluated; tasks evaluated on different numbers of episodes have no average."""
    paths = [result(tmp_path, "a", "T1", [1] * 20), result(tmp_path, "a", "T2", [0] * 20),
             result(tmp_path, "b", "T1", [0] * 20)]
    summary = summarize(load_results(paths), lambda r: r["method"], reference="a")
    assert summary["methods"]["a"]["average"]["rate"] == pytest.approx(0.5)
    assert summary["methods"]["b"]["average"] is None and list(summary["comparisons"]["b vs a"]) == ["T1"]
    lines = write_report(summary, tmp_path / "report").read_text().splitlines()
    assert "| b | 0 [0, 0] | – | – |" in lines
    shorter = summarize(load_results([paths[0], result(tmp_path, "c", "T2", [0] * 10, seeds=SEEDS[:10])]),
                        lambda r: "a")
    assert shorter["methods"]["a"]["tasks"]["T2"]["episodes"] == 10 and shorter["methods"]["a"]["average"] is None


def test_every_interval_is_torchrls_bootstrap_with_the_documented_settings(tmp_path):
    """Rates, task averages and paired differences: TorchRL's percentile bootstrap with 2,000 resamples at 95 % from
    a generator seeded 0, so anyone recomputes the report's numbers exactly from its result files. 400 episodes: the
    percentiles then fall between the values a resampling of another size or seed gives (with 20 episodes they
    fall on the same grid of 1/20 steps)."""
    import torch
    from torchrl.collectors import bootstrap_estimate, paired_comparison

    seeds, rng = list(range(400)), np.random.default_rng(3)
    outcomes = {(m, t): rng.random(len(seeds)) < p for m, p in (("a", 0.4), ("b", 0.6)) for t in ("T1", "T2")}
    summary = summarize(load_results([result(tmp_path, m, t, x, seeds) for (m, t), x in outcomes.items()]),
                        lambda r: r["method"], reference="a")

    def settings():
        return {"confidence": 0.95, "num_resamples": 2000, "generator": torch.Generator().manual_seed(0)}

    def rate(values):
        est = bootstrap_estimate(torch.tensor(values, dtype=torch.float32), statistic="mean", **settings())
        return {"rate": float(est["estimate"]), "ci_low": float(est["ci_low"]), "ci_high": float(est["ci_high"])}

    for m in ("a", "b"):
        row = summary["methods"][m]
        for t in ("T1", "T2"):
            assert {k: row["tasks"][t][k] for k in ("rate", "ci_low", "ci_high")} == rate(outcomes[m, t]), (m, t)
        assert row["average"] == rate((outcomes[m, "T1"].astype(float) + outcomes[m, "T2"]) / 2), m
    for t in ("T1", "T2"):
        b, a = (torch.tensor(outcomes[m, t], dtype=torch.float32) for m in ("b", "a"))
        pc = paired_comparison(b, a, statistic="mean", **settings())
        assert summary["comparisons"]["b vs a"][t] == {
            k: float(pc[k]) for k in ("estimate", "ci_low", "ci_high", "probability_of_improvement")}, t


def test_a_malformed_result_file_is_refused(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"task": "T1", "method": "a", "seeds": [1, 2], "episodes": [{"seed": 2, "success": True}]}))
    with pytest.raises(ValueError, match="seed list"):
        load_results([path])
    path.write_text(json.dumps({"task": "T1"}))
    with pytest.raises(ValueError, match="missing"):
        load_results([path])
    good = result(tmp_path, "a", "T1", [1] * 20)
    path.write_text(good.read_text()[:-40])  # a truncated result file
    with pytest.raises(ValueError, match=r"bad.json is corrupted \(expected an evaluation result in JSON, found "
                                         r"invalid JSON.*evaluate again"):
        load_results([path])


def test_a_result_file_of_the_old_format_names_the_renamed_key(tmp_path):
    record = json.loads(result(tmp_path, "a", "T1", [1] * 20).read_text())
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"policy": record.pop("method"), **record}))
    with pytest.raises(ValueError, match="under the key 'method', found it under 'policy'.*rename that key"):
        load_results([old])


def test_intervals_are_reproducible_whatever_the_global_rng(files):
    """The resampling has its own fixed seed: the same results give the same intervals, bit for bit, whatever
    torch's global generator holds."""
    import torch

    results = load_results(files[0])
    torch.manual_seed(1)
    first = summarize(results, lambda r: r["method"], reference="a")
    torch.manual_seed(2)
    assert summarize(results, lambda r: r["method"], reference="a") == first


def test_the_papers_table_averages_appear_when_a_report_spans_both_tables(tmp_path):
    """Table 1's UniVTAC average (and without InsertHDMI) and Table 2's real-robot average, each the mean of its
    own tasks only, seeds resampled jointly; a report of one table's tasks only shows just the overall average."""
    rng = np.random.default_rng(1)
    univtac, real = ["LiftBottle", "PullOutKey", "InsertHole", "InsertHDMI"], ["PressToaster", "InsertTube"]
    outcomes = {t: rng.random(len(SEEDS)) < p for t, p in zip(univtac + real, (0.2, 0.4, 0.6, 0.8, 0.1, 0.9))}
    paths = [result(tmp_path, "a", t, x) for t, x in outcomes.items()]
    summary = summarize(load_results(paths), lambda r: r["method"])
    assert summary["groups"] == {"UniVTAC avg": univtac, "UniVTAC w/o IHD": univtac[:3]}  # real-robot: 2 of 4 tasks
    row = summary["methods"]["a"]
    for name, over in summary["groups"].items():
        per_seed = np.mean([outcomes[t] for t in over], axis=0)  # (N,)
        assert row["groups"][name]["rate"] == pytest.approx(per_seed.mean())
        assert_interval(row["groups"][name], per_seed, tol=1 / (2 * len(SEEDS)) + 0.01)
    assert row["average"]["rate"] == pytest.approx(np.mean(list(outcomes.values())))
    md = write_report(summary, tmp_path / "report").read_text()
    header = next(line for line in md.splitlines() if line.startswith("| method"))
    assert header.strip("| ").split(" | ")[1:] == [*univtac, *real, "UniVTAC avg", "UniVTAC w/o IHD", "avg"]
    only = summarize(load_results(paths[:4]), lambda r: r["method"])  # UniVTAC's four alone: its average is "avg"
    assert only["groups"] == {"UniVTAC w/o IHD": univtac[:3]} and only["methods"]["a"]["groups"].keys() == {"UniVTAC w/o IHD"}
