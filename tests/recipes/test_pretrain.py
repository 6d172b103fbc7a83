"""The pretraining recipe end to end on a tiny synthetic dataset: both stages, exact resume after a
kill, and data-parallel training under torchrun."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from encoders import load_encoder, read_model
from envs.registry import BUILTIN_TASKS
from vtrl.data import build_dataset, write_episode
from vtrl.run_info import RunInfo

from ..data.conftest import make_steps

ROOT = Path(__file__).resolve().parents[2]
TINY_ENCODER = """
image_size = 16
tactile_size = [8, 8]
tactile_image_size = 16
patch_size = 8
vit_dim = 32
vit_depth = 2
trainable_blocks = 2
vit_heads = 2
token_dim = 32
num_heads = 2
memory_depth = 1
latent_depth = 1
latent_dim = 16
decoder_channels = 8
"""
TINY_TRAIN = """
encoder_preset = "{encoder}"
steps = {steps}
batch_size = 4
lr = 1e-3
warmup_steps = 2
ckpt_every = {ckpt_every}
log_every = 2
eval_batches = 1
"""


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("pretrain")
    files = []
    for i, task in enumerate(["LiftBottle", "InsertHole"] * 4):
        files.append(write_episode(root / f"e{i}.npz", make_steps(12, seed=i, image=16, tactile=8), task, i))
    data = build_dataset(files, root / "data", ["LiftBottle", "InsertHole"], bc_per_task=1, heldout_per_task=1)
    (root / "tiny_encoder.toml").write_text(TINY_ENCODER)
    return root, data


def preset(root, steps, ckpt_every):
    path = root / f"train_{steps}_{ckpt_every}.toml"
    path.write_text(TINY_TRAIN.format(encoder=root / "tiny_encoder.toml", steps=steps, ckpt_every=ckpt_every))
    return path


def pretrain(*args, launcher=(sys.executable, "-m"), timeout=600):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([*launcher, "recipes.pretrain", "--threads", "1", *args], cwd=ROOT, env=env,
                          check=True, capture_output=True, text=True, timeout=timeout)


def test_both_stages_and_diagnostics(setup):
    root, data = setup
    s1, s2 = root / "s1", root / "s2"
    pretrain("--stage", "1", "--data", str(data), "--out", str(s1), "--preset", str(preset(root, 6, 3)))
    run = pretrain("--stage", "2", "--data", str(data), "--out", str(s2), "--encoder", str(s1),  # the run folder
                   "--preset", str(preset(root, 6, 3)))
    assert f"{s1} is a run folder: using its checkpoint {s1 / 'checkpoint'}" in run.stdout
    assert json.loads((s1 / "checkpoint" / "trainer.json").read_text())["step"] == 6
    info = RunInfo.read(s2)
    assert info.stage == "stage2" and info.encoder == str((s1 / "checkpoint").resolve()) and info.resumed_at == 0
    assert info.data == str(data.resolve()) and info.settings["train"]["steps"] == 6
    diagnostics = json.loads((s2 / "diagnostics.json").read_text())
    assert diagnostics["split"] == "heldout" and {"rgb_psnr", "rgb_ssim", "rgb_mse", "depth_change_mse"} <= set(diagnostics)
    assert (s2 / "latents_pca.png").stat().st_size > 0
    assert list((s1 / "logs").rglob("loss.csv")) and list((s2 / "logs").rglob("rgb_psnr.csv"))
    # collapse diagnostics: in the summary, the CSV log (every log step, held-out batch) and the progress bar
    latent = diagnostics["latent"]
    assert latent["split"] == "heldout" and len(latent["kl_per_dim_values"]) == 16
    assert 0 <= latent["active_units"] <= 16 and latent["mu_p_std"] > 0 and latent["kl_per_dim"] >= 0
    for key in ("mu_p_std", "mu_p_std_ratio", "kl_per_dim", "active_units", "active_units_prior"):
        rows = (next((s2 / "logs").rglob(f"heldout/{key}.csv"))).read_text().split()
        assert [int(r.split(",")[0]) for r in rows] == [2, 4, 6], key
        assert next((s2 / "logs").rglob(f"eval/{key}.csv")).read_text().strip()
    assert "latent (heldout windows): mu_p_std " in run.stdout and "active_units" in run.stdout
    assert "mu_p_std=" in run.stderr and "au=" in run.stderr  # the progress bar's postfix
    assert "steps 5-6 fit only the conditional prior" in run.stdout  # prior_fit_fraction 0.25 of 6 steps
    encoder = load_encoder(s2 / "checkpoint")
    batch = {"rgb": torch.zeros(2, 5, 16, 16, 3, dtype=torch.uint8), "tactile_left": torch.zeros(2, 5, 8, 8, 3, dtype=torch.uint8),
             "tactile_right": torch.zeros(2, 5, 8, 8, 3, dtype=torch.uint8), "task_id": torch.tensor([0, 1])}
    assert encoder.encode(batch).shape == (2, 16)
    # the token whitening (the encoder config's token_whitening, on by default): fitted before the first step on
    # the seed's windows, saved with the deployed encoder, its spectrum summary in run.json
    assert set(info.derived["token_directions_above_1pct"]) == {"visual", "tactile"}
    for white in (encoder.whiten_visual, encoder.whiten_tactile):
        assert not torch.equal(white.matrix, torch.eye(32)) and white.mean.abs().sum() > 0


def test_paper_tokens_without_whitening(setup, tmp_path):
    """token_whitening = 0 (the paper): Stage II reads the tokens as they are, the whitening stays the identity."""
    root, data = setup
    (tmp_path / "paper_encoder.toml").write_text(TINY_ENCODER + "token_whitening = 0.0\n")
    train = tmp_path / "train.toml"
    train.write_text(TINY_TRAIN.format(encoder=tmp_path / "paper_encoder.toml", steps=2, ckpt_every=2))
    pretrain("--stage", "1", "--data", str(data), "--out", str(tmp_path / "s1"), "--preset", str(train))
    pretrain("--stage", "2", "--data", str(data), "--out", str(tmp_path / "s2"), "--encoder", str(tmp_path / "s1"),
             "--preset", str(train))
    encoder = load_encoder(tmp_path / "s2")
    assert encoder.cfg.token_whitening == 0.0 and "token_directions_above_1pct" not in RunInfo.read(tmp_path / "s2").derived
    for white in (encoder.whiten_visual, encoder.whiten_tactile):
        assert torch.equal(white.matrix, torch.eye(32)) and not white.mean.any()


def test_ablation_reaches_the_encoder_config(setup, tmp_path):
    root, data = setup
    s1 = tmp_path / "s1"
    pretrain("--stage", "1", "--data", str(data), "--out", str(s1), "--preset", str(preset(root, 2, 2)),
             "--ablation", "no-temporal-contrast", "--window-length", "3")
    cfg = read_model(s1)[0]
    assert cfg.temporal_contrast is False and cfg.window_length == 3
    s2 = tmp_path / "s2"
    pretrain("--stage", "2", "--data", str(data), "--out", str(s2), "--encoder", str(s1 / "checkpoint"),
             "--preset", str(preset(root, 2, 2)), "--ablation", "no-depth-prediction")
    cfg = read_model(s2)[0]
    assert cfg.depth_prediction is False and cfg.window_length == 3
    assert "depth_change_mse" not in json.loads((s2 / "diagnostics.json").read_text())


def test_stage1_only_deploys_an_existing_stage1_without_training(setup, tmp_path):
    """The pipeline's "Stage I only" ablation: the encoder's Stage I saved again with stage1_only=true, weights
    unchanged bit for bit (training it again gives the same ones: no Stage I loss reads the flag)."""
    root, data = setup
    s1 = tmp_path / "s1"
    pretrain("--stage", "1", "--data", str(data), "--out", str(s1), "--preset", str(preset(root, 2, 2)))
    only = tmp_path / "only"
    run = pretrain("--stage", "1", "--data", str(data), "--out", str(only), "--encoder", str(s1),
                   "--ablation", "stage1-only", "--preset", str(preset(root, 2, 2)))
    assert "deployed without training" in run.stdout and not (only / "logs").exists()
    a, b = load_file(only / "checkpoint" / "model.safetensors"), load_file(s1 / "checkpoint" / "model.safetensors")
    assert list(a) == list(b) and all(torch.equal(a[k], b[k]) for k in b)
    cfg, trained = read_model(only)[0], read_model(s1)[0]
    assert cfg.stage1_only and cfg.to_dict() == {**trained.to_dict(), "stage1_only": True}
    info = RunInfo.read(only)
    assert info.encoder == str((s1 / "checkpoint").resolve()) and info.derived == {"deployed_without_training": True}
    encoder = load_encoder(only)  # deployable: the feature mean_i s_i
    assert encoder.feature_dim == 32
    with pytest.raises(subprocess.CalledProcessError) as err:
        pretrain("--stage", "1", "--data", str(data), "--out", str(tmp_path / "x"), "--encoder", str(s1),
                 "--preset", str(preset(root, 2, 2)))
    assert "Stage I trains from scratch" in err.value.stderr and not (tmp_path / "x").exists()


def test_stage1_gives_every_task_of_its_data_a_token(setup, tmp_path):
    """The suite's eight tasks pretrain one encoder (the paper's multi-task pretraining): Stage I sizes the task
    tokens to its dataset (at least the preset's four), Stage II keeps Stage I's, and the encoder encodes every id."""
    root, two_tasks = setup
    tasks = list(BUILTIN_TASKS)
    files = [write_episode(tmp_path / f"e{i}.npz", make_steps(12, seed=i, image=16, tactile=8), task, i)
             for i, task in enumerate(tasks * 2)]
    data = build_dataset(files, tmp_path / "data", tasks, bc_per_task=0, heldout_per_task=0)
    pretrain("--stage", "1", "--data", str(two_tasks), "--out", str(tmp_path / "two"), "--preset", str(preset(root, 2, 2)))
    assert len(tasks) == 8 and read_model(tmp_path / "two")[0].num_tasks == 4  # two tasks keep the preset's four
    pretrain("--stage", "1", "--data", str(data), "--out", str(tmp_path / "s1"), "--preset", str(preset(root, 2, 2)))
    pretrain("--stage", "2", "--data", str(data), "--out", str(tmp_path / "s2"), "--encoder", str(tmp_path / "s1"),
             "--preset", str(preset(root, 2, 2)))
    assert read_model(tmp_path / "s1")[0].num_tasks == read_model(tmp_path / "s2")[0].num_tasks == 8
    encoder = load_encoder(tmp_path / "s2" / "checkpoint")
    window = {k: torch.zeros(8, 5, *shape, 3, dtype=torch.uint8) for k, shape in
              (("rgb", (16, 16)), ("tactile_left", (8, 8)), ("tactile_right", (8, 8)))}
    assert encoder.encode({**window, "task_id": torch.arange(8)}).shape == (8, 16)


def test_mismatched_dataset_is_refused(setup, tmp_path):
    root, data = setup
    with pytest.raises(subprocess.CalledProcessError) as err:
        pretrain("--stage", "1", "--data", str(data), "--out", str(tmp_path / "x"))  # the 64 px default encoder
    assert "collect with matching sizes" in err.value.stderr


@pytest.mark.slow
@pytest.mark.parametrize("stage", ["1", "2"])
def test_a_killed_run_resumes_exactly(setup, tmp_path, stage):
    """Stage II's resume also keeps the token whitening fitted before its first step (it is not fitted again)."""
    root, data = setup
    train = preset(root, 24, 4)
    init = []
    if stage == "2":
        pretrain("--stage", "1", "--data", str(data), "--out", str(tmp_path / "s1"), "--preset", str(preset(root, 2, 2)))
        init = ["--encoder", str(tmp_path / "s1")]
    straight = tmp_path / "straight"
    pretrain("--stage", stage, "--data", str(data), "--out", str(straight), "--preset", str(train), *init)

    killed = tmp_path / "killed"
    cmd = [sys.executable, "-m", "recipes.pretrain", "--threads", "1", "--stage", stage, "--data", str(data),
           "--out", str(killed), "--preset", str(train), *init]
    proc = subprocess.Popen(cmd, cwd=ROOT, env={**os.environ, "OMP_NUM_THREADS": "1"}, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    state = killed / "checkpoint" / "trainer.json"
    deadline = time.time() + 300
    while time.time() < deadline and not (state.exists() and json.loads(state.read_text())["step"] >= 8):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    saved = json.loads(state.read_text())["step"]
    assert 8 <= saved < 24
    pretrain("--stage", stage, "--data", str(data), "--out", str(killed), "--preset", str(train), *init)
    assert RunInfo.read(killed).resumed_at == saved
    a = load_file(killed / "checkpoint" / "model.safetensors")
    b = load_file(straight / "checkpoint" / "model.safetensors")
    assert stage == "1" or not torch.equal(b["encoder.whiten_tactile.matrix"], torch.eye(32))
    assert list(a) == list(b)
    for key in b:
        assert torch.equal(a[key], b[key]), key


@pytest.mark.slow
def test_torchrun_data_parallel(setup, tmp_path):
    root, data = setup
    torchrun = shutil.which("torchrun", path=str(Path(sys.executable).parent))
    out = tmp_path / "ddp"
    pretrain("--stage", "1", "--data", str(data), "--out", str(out), "--preset", str(preset(root, 4, 2)),
             launcher=(torchrun, "--nproc_per_node", "2", "--master_port", "29517", "-m"), timeout=120)
    run = RunInfo.read(out)
    assert run.derived["world_size"] == 2 and run.derived["windows_per_step"] == 8
    state = json.loads((out / "checkpoint" / "trainer.json").read_text())
    assert state["step"] == 4 and len(state["sampler"]) == 2 and state["sampler"][0] != state["sampler"][1]
