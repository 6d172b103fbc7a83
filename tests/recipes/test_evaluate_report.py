"""The evaluation and report recipes as subprocesses: a result file, then a report from it."""

import json
import subprocess
import sys
from pathlib import Path

from vtrl.bc import save_training_state
from vtrl.run_info import RunInfo

from ..policies.tiny_act import tiny_policy

ROOT = Path(__file__).resolve().parents[2]


def run(*args):
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, check=True, capture_output=True, text=True, timeout=600)


def test_evaluate_then_report(tmp_path):
    paths = []
    for i, variant in enumerate(["act-vision", "act-visuotactile"]):
        policy = tiny_policy(variant, seed=i).eval()
        info = RunInfo(stage="bc", seed=0, settings={}, task="InsertHDMI", variant=variant)
        ckpt = save_training_state(tmp_path / variant / "checkpoint", policy, policy.make_optimizer(), info,
                                   {"step": 0})
        info.write(tmp_path / variant)
        out = tmp_path / "eval" / f"{variant}.json"
        folder = ckpt if i == 0 else ckpt.parent  # a checkpoint folder, or the run folder holding it
        printed = run("recipes.evaluate", "--policy", str(folder), "--episodes", "2", "--workers", "1",
                      "--out", str(out)).stdout
        assert f"{variant} on InsertHDMI: success" in printed
        assert (f"using its checkpoint {ckpt}" in printed) == (folder != ckpt)
        paths.append(out)
    run("recipes.report", "--results", *map(str, paths), "--reference", "act-vision", "--out", str(tmp_path / "report"))
    summary = json.loads((tmp_path / "report" / "results.json").read_text())
    assert set(summary["methods"]) == {"act-vision", "act-visuotactile"} and summary["tasks"] == ["InsertHDMI"]
    assert "act-visuotactile vs act-vision" in (tmp_path / "report" / "report.md").read_text()
