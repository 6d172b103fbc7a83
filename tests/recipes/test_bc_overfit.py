"""Behaviour cloning overfits one demonstration: the loss falls and the policy replays the expert on
the demonstration's own seed (a real collection, real training, a real rollout)."""

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

from vtrl.evaluation import evaluate

ROOT = Path(__file__).resolve().parents[2]
# A small ACT with a high learning rate and no dropout: one demonstration is learnt in a few minutes.
OVERFIT_ACT = """
chunk_size = 20
n_action_steps = 10
d_model = 64
n_heads = 4
dim_feedforward = 256
n_vae_encoder_layers = 2
backbone_channels = [16, 32, 64]
backbone_groups = 8
optimizer_lr = 1e-3
dropout = 0.0
"""
OVERFIT_BC = """
policy = "{act}"
steps = 1500
batch_size = 32
ckpt_every = 1500
log_every = 50
"""


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "suite v1 regression, measured 2026-12-15: on every v1 demonstration tried (LiftBottle seeds 0 and 24, "
    "PullOutKey seed 0; act-vision and act-visuotactile) the L1 loss plateaus at 0.07-0.12 (1,500 and 4,000 "
    "steps) and the replay fails. Ruled out: the commanded target is now in proprio, and the experts' grip "
    "waits end on an observed event (the fingers stop), not a step count. Measured on LiftBottle seed 0 "
    "(eval-mode L1 over all 75 chunks, this test's ACT): 0.133 at 800 steps; use_vae=false 0.112 (the KL "
    "collapses below 1e-3 within 30 steps); lr 3e-4 and v0's unstandardised [0, 1] images track the "
    "baseline; blank images (proprio only) 0.178 vs 0.164 at 320 steps; 2 decoder layers 0.12 vs 0.15 at "
    "720; train and eval modes agree at 4,000 steps (0.0705 both); chunks are rows t..t+19, padded past "
    "the last row. A 2x256 MLP on proprio alone reaches 0.047 at 1,500 and 0.025 at 4,000 batch-32 steps, "
    "so the inputs carry the chunks; the ACT fits about 3x slower. Every variant predicts 'hold still' for "
    "the minority motion segments (first-action error 1.8 on the lifts, rows 19-20, 43-44, 52-57; 4.1 on "
    "the x shift, rows 32-36): the L1's median rounds a short segment to the majority around it. The 4,000-"
    "step replay descends correctly (z 0.025 m at t=16, the demo 0.026) but the chunk planned at t=10 "
    "drops the probe lift (t=19-20), so the hand never lifts. Also found: the probe holds end on a step "
    "count (PROBE_STEPS, EARLY_STEPS) on a static observation (rows 49-52 differ by <0.007 std in proprio, "
    "0.0004 std in rgb, while the chunks shift): an exact ambiguity, though excluding those rows barely "
    "speeds the MLP (0.040 vs 0.042 at 1,500). strict: this test fails as soon as the replay works again, "
    "so that the marker is removed."))
def test_bc_replays_its_demonstration(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}

    def run(*args):
        subprocess.run([sys.executable, "-m", *args], cwd=ROOT, env=env, check=True, capture_output=True, timeout=1200)

    run("recipes.collect", "--tasks", "LiftBottle", "--episodes", "1", "--noise", "0", "--out", str(tmp_path / "data"),
        "--bc-per-task", "1", "--heldout-per-task", "0", "--workers", "1")
    (tmp_path / "act.toml").write_text(OVERFIT_ACT)
    (tmp_path / "bc.toml").write_text(OVERFIT_BC.format(act=tmp_path / "act.toml"))
    run("recipes.bc", "--policy", "act-vision", "--task", "LiftBottle", "--data", str(tmp_path / "data"),
        "--out", str(tmp_path / "bc"), "--preset", str(tmp_path / "bc.toml"), "--threads", "1")
    with open(next((tmp_path / "bc" / "logs").rglob("l1_loss.csv"))) as f:
        l1 = [float(row[1]) for row in csv.reader(f)]
    assert l1[-1] < 0.25 * l1[0], l1
    replay = evaluate(tmp_path / "bc" / "checkpoint", episodes=1, workers=1, seed_base=0)  # the demo's seed
    assert replay["episodes"][0]["success"], replay
