"""The committed study (``results/study/``, see its README): every number of its report and of its probe tables is
recomputed here from the per-episode files committed beside it, as ``recipes/compare.py`` and ``recipes/probe.py``
compute them."""

import json
from pathlib import Path

import pytest

from recipes.compare import OURS, methods
from vtrl.probes import load_probes, summarize_probes
from vtrl.report import load_results, summarize

STUDY = Path(__file__).resolve().parents[1] / "results" / "study"


def _numbers(tree, prefix=()) -> dict:
    """The tree's leaves by path, less its ``file`` entries (paths of the machine that wrote it)."""
    if isinstance(tree, (dict, list)):
        items = tree.items() if isinstance(tree, dict) else enumerate(tree)
        return {k: v for key, sub in items if key != "file" for k, v in _numbers(sub, (*prefix, key)).items()}
    return {prefix: tree}


def test_the_success_table_is_its_per_episode_files():
    settings = json.loads((STUDY / "pipeline.json").read_text())
    label = {stem: method for method, (_, stem) in methods(settings["encoder_ablations"]).items()}
    files = sorted((STUDY / "results").glob("*/*.json"))
    assert {f.parent.name for f in files} == set(settings["policy_tasks"])
    assert len(files) == len(label) * len(settings["policy_tasks"])  # every method on every policy task
    results = load_results(files)
    assert all(len(r["episodes"]) == settings["eval_episodes"] for r in results)
    summary = summarize(results, lambda r: label[Path(r["file"]).stem], reference=OURS)
    committed = json.loads((STUDY / "results.json").read_text())
    assert _numbers(summary) == pytest.approx(_numbers(committed), abs=1e-6)
    # the report's table cell of one method and task, from the same numbers
    row = next(line for line in (STUDY / "report.md").read_text().splitlines() if line.startswith(f"| {OURS} |"))
    cell = summary["methods"][OURS]["tasks"][settings["policy_tasks"][0]]
    assert f"| {100 * cell['rate']:.0f} [{100 * cell['ci_low']:.0f}, {100 * cell['ci_high']:.0f}] |" in row


@pytest.mark.parametrize("task", ["LiftBottle", "PressToaster"])
def test_the_probe_tables_are_their_per_episode_files(task):
    folder = STUDY / "probes" / task
    files = sorted((folder / "probes").glob("*.json"))
    assert {"vt_muse", "tactile", "vt_muse-stage1-only"} <= {f.stem for f in files}
    summary = summarize_probes(load_probes(files))
    committed = json.loads((folder / "probes.json").read_text())
    assert _numbers(summary) == pytest.approx(_numbers(committed), abs=1e-6)
