"""The main job end to end on a tiny budget: every stage runs, the report's numbers are those of the
per-episode files (the probe tables those of the probe files), and a second run skips the finished stages."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ..vtrl.test_report import assert_interval

ROOT = Path(__file__).resolve().parents[2]

TINY_RL = """
num_envs = 2
frames_per_batch = 256
minibatch_size = 128
eval_every = 256
episodes = 2
eval_workers = 1
"""

TINY_PIPELINE = """
tasks = ["LiftBottle"]
episodes = 7
bc_per_task = 3
heldout_per_task = 2
stage1_steps = 2
stage2_steps = 2
bc_steps = 2
probe_episodes = 3
probe_replays = 2
probe_heldout = 1
rl_preset = "{rl}"
rl_frames = 512
sb3_frames = 256
eval_episodes = 3
eval_workers = 1
videos = 1
threads = 1
"""


def _per_episode(out: Path) -> dict:
    """Every per-episode record of a main job's folder, by path: the evaluations' episodes (the result files name
    their folder, so only their episodes), the RL evaluations' and the training episodes of RL and SB3, and the
    probes' held-out episode scores (their settings name the folder)."""
    task = out / "LiftBottle"
    files = [*(out / "report" / "results").rglob("*.json"), *(task / "rl" / "evals").glob("*.json")]
    records = {str(p.relative_to(out)): json.loads(p.read_text())["episodes"] for p in files}
    probes = {str(p.relative_to(out)): json.loads(p.read_text())["hidden"] for p in (task / "probe" / "probes").glob("*.json")}
    return records | probes | {str(p.relative_to(out)): p.read_text() for p in task.glob("*/episodes.csv")}


def _mean(values):
    return sum(values) / len(values)


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_main_job_writes_a_report_computed_from_its_episode_files(tmp_path):
    (tmp_path / "rl.toml").write_text(TINY_RL)
    preset = tmp_path / "pipeline.toml"
    preset.write_text(TINY_PIPELINE.format(rl=tmp_path / "rl.toml"))
    out = tmp_path / "main"
    cmd = [sys.executable, "-m", "recipes.pipeline", "--preset", str(preset), "--out", str(out)]
    first = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=800)
    assert first.returncode == 0, first.stderr[-3000:]
    report = out / "report" / "report.md"
    assert f"report: {report}" in first.stdout.splitlines()[-1]

    summary = json.loads((out / "report" / "results.json").read_text())
    files = sorted((out / "report" / "results" / "LiftBottle").glob("*.json"))
    assert len(files) == 5  # three BC variants, RL-tuned, SB3
    successes = {}
    for method, row in summary["methods"].items():
        cell = row["tasks"]["LiftBottle"]
        record = json.loads(Path(cell["file"]).read_text())
        assert record["seeds"] == [100_000, 100_001, 100_002]
        successes[method] = [float(e["success"]) for e in record["episodes"]]
        assert cell["rate"] == pytest.approx(_mean(successes[method]))
        assert_interval(cell, successes[method], tol=1 / 3 + 1e-6)  # 3 episodes: rates in steps of 1/3
    for name, per_task in summary["comparisons"].items():
        method, reference = name.split(" vs ")
        diff = [a - b for a, b in zip(successes[method], successes[reference])]
        assert per_task["LiftBottle"]["estimate"] == pytest.approx(_mean(diff))
    assert "act-vt-muse + residual PPO vs act-vt-muse (BC)" in summary["comparisons"]

    curves = json.loads((out / "report" / "curves.json").read_text())["LiftBottle"]
    evaluation = curves["act-vt-muse + residual PPO, evaluation"]
    assert [p["frames"] for p in evaluation] == [0, 256, 512]
    for point in evaluation:
        record = json.loads(Path(point["file"]).read_text())
        assert point["rate"] == pytest.approx(_mean([float(e["success"]) for e in record["episodes"]]))
    text = report.read_text()
    assert "## Verdicts" in text and "curves_LiftBottle.png" in text
    assert (out / "report" / "curves_LiftBottle.png").stat().st_size > 0
    assert list((out / "report" / "videos").glob("*/LiftBottle_100000.mp4"))
    assert "(videos/act-vt-muse-tuned/LiftBottle_100000.mp4)" in text
    # The probe tables: every feature, each cell the mean of its file's held-out episode scores.
    assert "## Probes of the hidden variables" in text and "### LiftBottle: com_offset (R²)" in text
    for feature in ("camera", "proprio", "tactile", "vt_muse", "act_tactile_tokens"):
        record = json.loads((out / "LiftBottle" / "probe" / "probes" / f"{feature}.json").read_text())
        for label, cell in record["hidden"]["mass"]["bins"].items():
            scores = [e["score"] for e in cell["episodes"]]
            assert f"| {feature} ({record['dim']}) | " in text and len(scores) == 2  # sequence 2's two replays
        first = record["hidden"]["mass"]["bins"][record["bins"][1]]["episodes"]
        row = next(line for line in text.split("### LiftBottle: mass")[1].splitlines() if line.startswith(f"| {feature} ("))
        assert f"{_mean([e['score'] for e in first]):.2f} [" in row

    again = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-3000:]
    assert again.stdout.count("done before, skipped") == len(list((out / "stages").glob("*.json"))) == 10

    # A second run into another folder, on the same machine: every per-episode result is the same (evaluations,
    # residual PPO's learning curve, the training episodes of residual PPO and SB3).
    twin = tmp_path / "twin"
    second = subprocess.run([*cmd[:-1], str(twin)], cwd=ROOT, capture_output=True, text=True, timeout=800)
    assert second.returncode == 0, second.stderr[-3000:]
    assert _per_episode(twin) == _per_episode(out) and len(_per_episode(out)) == 5 + 3 + 5 + 2

    # Known outcomes (2 BC steps succeed nowhere): the report stage, run again, must follow the files.
    known = {"act-vt-muse": [True, False, True], "act-vt-muse-tuned": [True, True, True],
             "act-vision": [False, False, True]}
    for name, outcomes in known.items():
        path = out / "report" / "results" / "LiftBottle" / f"{name}.json"
        record = json.loads(path.read_text())
        record["episodes"] = [{**e, "success": x} for e, x in zip(record["episodes"], outcomes, strict=True)]
        path.write_text(json.dumps(record))
    (out / "stages" / "compare.json").unlink()
    third = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert third.returncode == 0, third.stderr[-3000:]
    summary = json.loads((out / "report" / "results.json").read_text())
    ours, tuned = "act-vt-muse (BC)", "act-vt-muse + residual PPO"
    rates = {m: row["tasks"]["LiftBottle"]["rate"] for m, row in summary["methods"].items()}
    assert rates[ours] == pytest.approx(2 / 3) and rates[tuned] == 1.0 and rates["act-vision (BC)"] == pytest.approx(1 / 3)
    assert rates["act-visuotactile (BC)"] == pytest.approx(_mean(successes["act-visuotactile (BC)"]))  # untouched
    comparison = summary["comparisons"][f"{tuned} vs {ours}"]["LiftBottle"]
    assert comparison["estimate"] == pytest.approx(1 / 3) and comparison["probability_of_improvement"] == pytest.approx(2 / 3)
    text = report.read_text()
    assert f"| {tuned} | 100 [100, 100] | 100 [100, 100] |" in text and f"| {ours} | 67 [" in text
    assert f"- LiftBottle: {tuned} does not beat {ours} on these initial conditions (+33 points" in text
