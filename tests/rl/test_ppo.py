"""Residual PPO (recipes/rl.py): it learns a task whose solution needs the feature, it resumes after a kill,
and it runs on the real stack (ParallelEnv, VT-MUSE transform, base policy, evaluations of saved policies)."""

import csv
import json
import shutil
import sys

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from torchrl.envs.utils import ExplorationType, set_exploration_type

from encoders.checkpoint import read_checkpoint
from recipes import rl
from vtrl.evaluation import evaluate, load_policy
from vtrl.policies import ACTPolicy
from vtrl.rl.residual import AGENT_KIND, ResidualAgent, ResidualConfig, ResidualPolicy
from vtrl.rl.return_scaler import ReturnScaler
from vtrl.run_info import RunInfo
from vtrl.training.cli import parse_args

from ..vtrl.dense_reward import returns_vary, save_dense
from .kill import kill_after
from .reach import make_reach_env
from .train_reach import ReachAgent, reach_args, use_reach


def deterministic_success(agent, episodes: int = 100) -> float:
    env = make_reach_env(1)
    wins = 0
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for seed in range(episodes):
            td = env.rollout(40, agent.policy, tensordict=env.reset(seed=10_000 + seed), auto_reset=False)
            wins += int(td["next", "terminated"].any())
    return wins / episodes


@pytest.mark.slow
def test_ppo_learns_to_use_the_feature(bc_dir, tmp_path, monkeypatch):
    use_reach(monkeypatch.setattr)
    start = ResidualAgent(ResidualConfig(hidden_sizes=(64, 64), vt_feature_dim=2, proprio_dim=2, action_dim=2))
    before = deterministic_success(start)  # the zero residual: the base alone
    assert 0.1 < before < 0.5  # the goal near its path
    policy = rl.main(reach_args(bc_dir, tmp_path / "run", 16_384, lr=1e-3))
    after = deterministic_success(ResidualPolicy.from_pretrained(policy).agent)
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
    # float64 statistics, SB3's start (count 1e-4): equal to float32 rounding of the float64 reference
    torch.testing.assert_close(scaled, reward / float(np.sqrt(var + 1e-8)), rtol=1e-7, atol=0)
    assert scaler.returns.tolist() == pytest.approx([2.0, 1 + 0.9 + 0.81 + 0.729])
    assert scaler.rms.var.dtype == torch.float64 and scaler.state()["count"] == pytest.approx(8 + 1e-4, abs=1e-12)


def test_return_scaler_clips_both_ways():
    scaler = ReturnScaler(0.0, num_envs=2, clip=3.0)
    scaler(torch.ones(2, 64, 1) * 1e-3, torch.zeros(2, 64, 1, dtype=torch.bool))  # a return std of about 1e-3
    big = scaler(torch.tensor([[1.0], [-1.0]])[:, None], torch.zeros(2, 1, 1, dtype=torch.bool))
    assert big.flatten().tolist() == [3.0, -3.0]


def test_bad_settings_are_refused():
    required = {"policy": "p", "out": "o", "frames": 1}
    with pytest.raises(ValueError, match="multiple of num_envs"):
        rl.Args(**required, num_envs=3, frames_per_batch=1024)
    with pytest.raises(ValueError, match="minibatch_size"):
        rl.Args(**required, frames_per_batch=1000, minibatch_size=256)
    with pytest.raises(ValueError, match="reward_type"):
        rl.Args(**required, reward_type="shaped")
    with pytest.raises(ValueError, match="backend: expected one of"):
        rl.Args(**required, backend="threads")


def test_the_presets_load_into_args_and_flags_override_them():
    for preset in ("rl_cpu_quick", "rl_paper"):
        args = parse_args(rl.Args, ["--policy", "p", "--out", "o", "--frames", "8", "--preset", preset])
        assert args.preset == preset and args.gae_lambda == 0.95 and len(args.hidden_sizes) == 2
    args = parse_args(rl.Args, ["--policy", "p", "--out", "o", "--frames", "8", "--episodes", "3", "--gamma", "0.9"])
    assert (args.backend, args.num_collectors, args.episodes, args.gamma) == ("process", 2, 3, 0.9)


class Resumed(Exception):
    """Raised where the resumed loop would start: the state it would start from is in ``args[0]``."""


def state_at_loop_start(monkeypatch, bc_dir, out, total) -> dict:
    """Run the recipe into ``out`` (``total`` frames) up to its collector, and return the state its loop would
    start from: the agent's tensors, the optimiser's state, the return scaler's, torch's RNG."""
    seen = {}

    class Agent:
        @staticmethod
        def for_base(*args, **kwargs):
            seen["agent"] = ReachAgent.for_base(*args, **kwargs)
            return seen["agent"]

    class Scaler(ReturnScaler):
        def __init__(self, *args):
            super().__init__(*args)
            seen["scaler"] = self

    adam = torch.optim.Adam

    def optimizer(*args, **kwargs):
        seen["optimizer"] = adam(*args, **kwargs)
        return seen["optimizer"]

    def stop(*args, **kwargs):
        raise Resumed({"tensors": {k: v.clone() for k, v in seen["agent"].tensors().items()},
                       "optimizer": seen["optimizer"].state_dict(), "scaler": seen["scaler"].state(),
                       "rng": torch.get_rng_state()})

    with monkeypatch.context() as m:
        use_reach(m.setattr)
        m.setattr(rl, "ResidualAgent", Agent)
        m.setattr(rl, "ReturnScaler", Scaler)
        m.setattr(torch.optim, "Adam", optimizer)
        m.setattr(rl, "make_collector", stop)
        with pytest.raises(Resumed) as stopped:
            rl.main(reach_args(bc_dir, out, total))
    return stopped.value.args[0]


@pytest.mark.timeout(300)
def test_a_killed_run_resumes_from_its_last_iteration(bc_dir, tmp_path, monkeypatch):
    """After a kill -9, the same command restores what the last checkpoint saved (weights, optimiser moments
    and step counts, return statistics, RNG) and finishes the run."""
    out, total = tmp_path / "run", 8192
    done_at_kill = kill_after([sys.executable, "-m", "tests.rl.train_reach", bc_dir, str(out), str(total)], out,
                              2048)["frames"]
    assert 2048 <= done_at_kill < total
    saved = read_checkpoint(out / "checkpoint", AGENT_KIND)

    start = state_at_loop_start(monkeypatch, bc_dir, out, total)
    assert saved.tensors.keys() == start["tensors"].keys()
    for name, tensor in saved.tensors.items():
        assert torch.equal(start["tensors"][name], tensor), name
    updates = saved.trainer["iteration"] * 4 * (1024 // 256)  # epochs x minibatches per iteration
    adam = start["optimizer"]["state"]
    assert len(adam) == len(list(ResidualAgent(ReachAgent.for_base(None, ResidualConfig(), 2).config).parameters()))
    assert all(float(p["step"]) == updates and p["exp_avg_sq"].abs().sum() > 0 for p in adam.values())
    assert start["scaler"] == saved.trainer["reward_stats"] and start["scaler"]["count"] > done_at_kill / 2
    assert torch.equal(start["rng"], torch.tensor(saved.trainer["torch_rng"], dtype=torch.uint8))

    use_reach(monkeypatch.setattr)
    rl.main(reach_args(bc_dir, out, total))  # the same command again
    assert RunInfo.read(out).resumed_at == done_at_kill
    ckpt = read_checkpoint(out / "checkpoint", AGENT_KIND)
    assert ckpt.trainer["frames"] == total and ckpt.trainer["iteration"] == total // 1024
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    frames = [int(r["frames"]) for r in rows]
    assert frames == sorted(frames) and frames[-1] == total
    assert not list(out.glob(".*tmp*"))  # atomic checkpoints leave nothing behind

    with pytest.raises(ValueError, match="other PPO settings"):
        rl.main(reach_args(bc_dir, out, total, lr=1e-3))


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_episode_rows_of_an_interrupted_iteration_are_logged_once(bc_dir, tmp_path, monkeypatch):
    """A run that dies after logging an iteration's episodes but before its checkpoint: the resumed run's
    ``episodes.csv`` equals that of a run resumed from the same checkpoint with only the checkpointed rows,
    so no row is lost or repeated (and two resumes from one checkpoint train alike, bit for bit)."""
    use_reach(monkeypatch.setattr)
    write = rl.write_checkpoint

    def dies_at_the_second(folder, *args, trainer, **kwargs):
        if trainer["iteration"] == 2:
            raise KeyboardInterrupt("killed")
        return write(folder, *args, trainer=trainer, **kwargs)

    out, copy = tmp_path / "run", tmp_path / "copy"  # the checkpoint names --out: resume both at ``out``
    with monkeypatch.context() as m:
        m.setattr(rl, "write_checkpoint", dies_at_the_second)
        with pytest.raises(KeyboardInterrupt):
            rl.main(reach_args(bc_dir, out, 3072))
    rows = list(csv.reader((out / "episodes.csv").open()))
    assert {r[0] for r in rows[1:]} == {"1024", "2048"}  # the second iteration logged, not checkpointed
    shutil.copytree(out, copy)
    rl.main(reach_args(bc_dir, out, 3072))
    resumed = (out / "episodes.csv").read_text(), read_checkpoint(out / "checkpoint", AGENT_KIND).tensors
    shutil.rmtree(out)
    shutil.copytree(copy, out)
    with (out / "episodes.csv").open("w", newline="") as f:
        csv.writer(f).writerows([r for r in rows if r[0] != "2048"])
    rl.main(reach_args(bc_dir, out, 3072))
    assert resumed[0] == (out / "episodes.csv").read_text()
    tensors = read_checkpoint(out / "checkpoint", AGENT_KIND).tensors
    assert all(torch.equal(resumed[1][k], tensors[k]) for k in tensors)


@pytest.mark.timeout(300)
def test_residual_ppo_over_a_bc_checkpoint_on_the_real_stack(bc_dir, tmp_path, capsys):
    bc_run = tmp_path / "bc"  # a BC run folder: its checkpoint/ is the base, evaluated on the dense reward
    save_dense(ACTPolicy.from_pretrained(bc_dir), bc_run / "checkpoint", RunInfo.read(bc_dir))
    args = rl.Args(policy=str(bc_run), out=str(tmp_path / "rl"), frames=512, frames_per_batch=256,
                   minibatch_size=128, eval_every=512, episodes=1, eval_workers=1)
    policy_dir = rl.main(args)
    assert f"using its checkpoint {bc_run / 'checkpoint'}" in capsys.readouterr().out  # it says which one
    evals = sorted(p.name for p in (tmp_path / "rl" / "evals").iterdir())
    assert evals == ["frames_00000000.json", "frames_00000512.json"]
    first = json.loads((tmp_path / "rl" / "evals" / evals[0]).read_text())
    assert returns_vary(first)  # its records carry the trajectory
    assert first["episodes"] == evaluate(bc_run, episodes=1, workers=1)["episodes"]  # 0 frames: the BC policy
    run = RunInfo.read(policy_dir)
    assert run.policy == str((bc_run / "checkpoint").resolve())
    assert run.frames == 512 and run.method == "act-vt-muse+residual-ppo" and run.task == "LiftBottle"
    assert run.stage == "rl" and run.settings == {**args.settings(), "total_frames": 512}
    assert RunInfo.read(tmp_path / "rl").frames is None and RunInfo.read(tmp_path / "rl").settings == run.settings
    assert isinstance(load_policy(tmp_path / "rl"), ResidualPolicy)  # the run folder: its policy/
    rows = list(csv.DictReader((tmp_path / "rl" / "episodes.csv").open()))
    assert rows and all(int(r["length"]) <= 120 for r in rows)
    logs = tmp_path / "rl" / "logs" / "residual_ppo" / "scalars"
    assert (logs / "train" / "loss_objective.csv").exists() and (logs / "eval" / "success_rate.csv").exists()
    assert (logs / "perf" / "update_seconds.csv").exists()


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_two_runs_with_the_direct_backend_are_bit_identical(bc_dir, tmp_path):
    """The real stack (the VT-MUSE transform, the base policy, the residual's sampling; one env, stepped in the
    learner: ParallelEnv workers reproduce their seeded episodes, tests/rl/test_collectors.py) on one machine: the
    same command gives the same weights, optimiser state, return statistics and training episodes, bit for bit."""
    runs = []
    for name in ("first", "second"):
        rl.main(rl.Args(policy=bc_dir, out=str(tmp_path / name), frames=256, num_envs=1, frames_per_batch=128,
                        minibatch_size=64, reward_type="dense", eval_at_start=False, eval_every=0))
        runs.append((read_checkpoint(tmp_path / name / "checkpoint", AGENT_KIND),
                     (tmp_path / name / "episodes.csv").read_bytes()))
    (first, first_episodes), (second, second_episodes) = runs
    assert first.tensors.keys() == second.tensors.keys()
    assert all(torch.equal(first.tensors[k], second.tensors[k]) for k in first.tensors)
    assert first.trainer["reward_stats"] == second.trainer["reward_stats"]
    assert first_episodes == second_episodes and first_episodes.count(b"\n") > 1  # some episodes ended
    moments = [load_file(str(c.path / "optimizer.safetensors")) for c in (first, second)]  # Adam's
    assert moments[0].keys() == moments[1].keys() and all(torch.equal(moments[0][k], moments[1][k]) for k in moments[0])


@pytest.mark.timeout(300)
def test_ppo_collects_through_torchrl_process_collectors(bc_dir, tmp_path):
    args = rl.Args(policy=bc_dir, out=str(tmp_path / "run"), frames=512, num_envs=1, backend="process",
                   num_collectors=2, frames_per_batch=256, minibatch_size=128, eval_at_start=False, eval_every=0)
    rl.main(args)
    ckpt = read_checkpoint(tmp_path / "run" / "checkpoint", AGENT_KIND)
    assert ckpt.trainer["frames"] == 512 and ckpt.trainer["iteration"] == 2
    rows = list(csv.DictReader((tmp_path / "run" / "episodes.csv").open()))
    assert len(rows) >= 2  # 128 steps per env and batch: each of the two envs ends a 120-step episode
