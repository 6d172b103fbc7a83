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
act_preset = "{act}"
steps = 1500
batch_size = 32
ckpt_every = 1500
log_every = 50
"""


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "suite v1 regression (2026-12-15): ACT's L1 on one LiftBottle demonstration plateaus at 0.07-0.10 (lr 1e-3 "
    "and 3e-4, 1,500-4,000 steps; a 2x256 MLP on proprio alone reaches 0.017 and its replay lifts the bottle), "
    "rounding the short motion segments (the probe lift) to the holds around them, so the replay never lifts. "
    "Not the cause: the commanded pose (now in proprio), the grip waits (now end when the fingers stop), the "
    "CVAE, image standardisation, the chunk sampler, train/eval mode. On 40 demos lr 1e-3 collapses the "
    "encoder's tokens to one vector (std across tokens 1e-5 after 4 layers): a post-norm stability limit. "
    "Measured since (2026-12-15, s7): the demo's timed probe hold (the expert's PROBE_STEPS counter) gives rows 47-52 "
    "whose proprio agrees to 1e-5 while their action chunks differ (the final lift starts at 52), so act-vision "
    "queried inside the hold cannot tell when to lift and keeps holding; the replay also drops the lifts at 19-20 "
    "and 43-44 that unique states precede (under-fitting; train L1 still falling, 0.068 at 1,500 steps). "
    "strict: fails as soon as the replay works, so the marker goes."))
def test_bc_replays_its_demonstration(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}

    def run(*args):
        subprocess.run([sys.executable, "-m", *args], cwd=ROOT, env=env, check=True, capture_output=True, timeout=1200)

    run("recipes.collect", "--tasks", "LiftBottle", "--episodes", "1", "--noise", "0", "--out", str(tmp_path / "data"),
        "--bc-per-task", "1", "--heldout-per-task", "0", "--workers", "1")
    (tmp_path / "act.toml").write_text(OVERFIT_ACT)
    (tmp_path / "bc.toml").write_text(OVERFIT_BC.format(act=tmp_path / "act.toml"))
    run("recipes.bc", "--variant", "act-vision", "--task", "LiftBottle", "--data", str(tmp_path / "data"),
        "--out", str(tmp_path / "bc"), "--preset", str(tmp_path / "bc.toml"), "--threads", "1")
    with open(next((tmp_path / "bc" / "logs").rglob("l1_loss.csv"))) as f:
        l1 = [float(row[1]) for row in csv.reader(f)]
    assert l1[-1] < 0.25 * l1[0], l1
    replay = evaluate(tmp_path / "bc" / "checkpoint", episodes=1, workers=1, seed_base=0)  # the demo's seed
    assert replay["episodes"][0]["success"], replay
