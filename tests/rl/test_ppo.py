"""Residual PPO: it learns a task whose solution needs the feature, it resumes after a kill, and it runs on the
real stack (ParallelEnv, VT-MUSE transform, base policy, evaluations of saved policies)."""

import csv
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from vtrl.evaluation import evaluate, load_policy
from vtrl.rl.ppo import PPOConfig, ResidualPPO, ReturnScaler
from vtrl.rl.residual import ResidualPolicy
from vtrl.run_info import RunInfo

from .reach import make_reach_env
from .train_reach import make_trainer

ROOT = Path(__file__).resolve().parents[2]


def deterministic_success(agent, episodes: int = 100) -> float:
    env = make_reach_env(1)
    wins = 0
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for seed in range(episodes):
            td = env.rollout(40, agent.policy, tensordict=env.reset(seed=10_000 + seed), auto_reset=False)
            wins += int(td["next", "terminated"].any())
    return wins / episodes


@pytest.mark.slow
def test_ppo_learns_to_use_the_feature(tmp_path):
    trainer = make_trainer(tmp_path / "run", lr=1e-3)
    before = deterministic_success(trainer.agent)
    assert 0.1 < before < 0.5  # the base alone: the goal near its path
    trainer.fit(16_384)
    after = deterministic_success(trainer.agent)
    assert after >= 0.8 and after > before + 0.3, (before, after)


def test_return_scaler_matches_a_direct_computation():
    gamma = 0.9
    scaler = ReturnScaler(gamma, num_envs=2)
    reward = torch.tensor([[0.0, 1.0, 0.0, 2.0], [1.0, 1.0, 1.0, 1.0]])[..., None]  # (E=2, T=4, 1)
    done = torch.tensor([[False, True, False, False], [False, False, False, False]])[..., None]
    scaled = scaler(reward, done)
    returns = []
    for e in range(2):
        g = 0.0
        for t in range(4):
            g = gamma * g + reward[e, t, 0].item()
            returns.append(g)
            if done[e, t, 0]:
                g = 0.0
    var = (np.var(returns) * 8 + 1.0 * 1e-4 + np.mean(returns) ** 2 * 1e-4 * 8 / (8 + 1e-4)) / (8 + 1e-4)
    torch.testing.assert_close(scaled, reward / float(np.sqrt(var + 1e-8)), rtol=1e-5, atol=1e-6)
    assert scaler.returns.tolist() == pytest.approx([2.0, 1 + 0.9 + 0.81 + 0.729])


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="multiple of num_envs"):
        PPOConfig(num_envs=3, frames_per_batch=1024)
    with pytest.raises(ValueError, match="minibatch_size"):
        PPOConfig(frames_per_batch=1000, minibatch_size=256)
    with pytest.raises(ValueError, match="reward_type"):
        PPOConfig(reward_type="shaped")


@pytest.mark.timeout(300)
def test_a_killed_run_resumes_from_its_last_iteration(tmp_path):
    out, total = tmp_path / "run", 8192
    proc = subprocess.Popen([sys.executable, "-m", "tests.rl.train_reach", str(out), str(total)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    state = out / "checkpoint" / "trainer.json"
    deadline = time.monotonic() + 200
    while not (state.exists() and json.loads(state.read_text())["frames"] >= 2048):
        assert proc.poll() is None and time.monotonic() < deadline, "the run ended or stalled before the kill"
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_at_kill = json.loads(state.read_text())["frames"]
    assert 2048 <= done_at_kill < total

    trainer = make_trainer(out)  # the same command again
    assert trainer.frames == done_at_kill and trainer.iteration == done_at_kill // 1024
    saved = {k: v.clone() for k, v in trainer.agent.tensors().items()}
    trainer.fit(total)
    assert trainer.frames == total and trainer.iteration == total // 1024
    assert any(not torch.equal(saved[k], v) for k, v in trainer.agent.tensors().items())  # it went on learning
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    frames = [int(r["frames"]) for r in rows]
    assert frames == sorted(frames) and frames[-1] == total
    assert not list(out.glob(".*tmp*"))  # atomic checkpoints leave nothing behind

    with pytest.raises(ValueError, match="other PPO settings"):
        make_trainer(out, lr=1e-3)


@pytest.mark.timeout(300)
def test_residual_ppo_over_a_bc_checkpoint_on_the_real_stack(bc_dir, tmp_path):
    config = PPOConfig(frames_per_batch=256, minibatch_size=128, eval_every=512, eval_episodes=1, eval_workers=1)
    bc_run = tmp_path / "bc"  # a BC run folder: its checkpoint/ is the base
    shutil.copytree(bc_dir, bc_run / "checkpoint")
    trainer = ResidualPPO.from_bc(config, bc_run, tmp_path / "rl")
    assert trainer.run.policy == str((bc_run / "checkpoint").resolve())
    policy_dir = trainer.fit(512)
    evals = sorted(p.name for p in (tmp_path / "rl" / "evals").iterdir())
    assert evals == ["frames_00000000.json", "frames_00000512.json"]
    first = json.loads((tmp_path / "rl" / "evals" / evals[0]).read_text())
    assert first["episodes"] == evaluate(bc_dir, episodes=1, workers=1)["episodes"]  # 0 frames: the BC policy
    run = RunInfo.read(policy_dir)
    assert run.frames == 512 and run.method == "act-vt-muse+residual-ppo" and run.task == "LiftBottle"
    assert run.stage == "rl" and run.settings == {**config.to_dict(), "total_frames": 512}
    assert RunInfo.read(tmp_path / "rl").frames is None and RunInfo.read(tmp_path / "rl").settings == run.settings
    assert isinstance(load_policy(tmp_path / "rl"), ResidualPolicy)  # the run folder: its policy/
    rows = list(csv.DictReader((tmp_path / "rl" / "episodes.csv").open()))
    assert rows and all(int(r["length"]) <= 120 for r in rows)
    logs = tmp_path / "rl" / "logs" / "residual_ppo" / "scalars"
    assert (logs / "train" / "loss_objective.csv").exists() and (logs / "eval" / "success_rate.csv").exists()


@pytest.mark.timeout(180)
def test_ppo_collects_through_torchrl_process_collectors(tmp_path):
    import functools

    from vtrl.rl import ResidualAgent, ResidualConfig

    torch.manual_seed(0)
    agent = ResidualAgent(ResidualConfig(hidden_sizes=(16,), vt_feature_dim=2, proprio_dim=2, action_dim=2))
    config = PPOConfig(num_envs=2, backend="process", num_collectors=2, frames_per_batch=512, minibatch_size=128,
                       eval_at_start=False)
    trainer = ResidualPPO(config, agent, functools.partial(make_reach_env, 2), tmp_path / "run")
    trainer.fit(1024)
    assert trainer.frames == 1024 and trainer.iteration == 2
    assert trainer.scaler.returns.shape == (4,)  # 2 collectors x 2 envs
    rows = list(csv.DictReader((tmp_path / "run" / "episodes.csv").open()))
    assert len(rows) >= 4 * 512 // 40 // 2  # 40-step episodes at most, in all four envs
