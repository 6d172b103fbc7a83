"""The SB3 PPO baseline: the SB3 ``VecEnv`` contract on the TorchRL env stack, training, and the pickle-free
policy folder under the evaluation protocol. A tiny random-weight encoder, 16 px camera, 8x8 tactile, two
envs in one process (``SerialEnv``)."""

import csv
import functools
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from torch import nn
from torchrl.envs import Compose, InitTracker, RewardSum, SerialEnv, StepCounter, TransformedEnv

import envs
from stable_baselines3 import PPO

from encoders.checkpoint import read_checkpoint, write_checkpoint
from recipes import sb3_baseline
from recipes.sb3_baseline import EPISODE_COLUMNS, Args
from vtrl.evaluation import evaluate
from vtrl.rl.env import make_rl_env, make_task_env
from vtrl.rl.sb3_policy import CHECKPOINT_KIND, SB3Policy, sb3_policy_kwargs
from vtrl.rl.sb3_vec_env import OBSERVATION_KEYS, TorchRLVecEnv
from vtrl.run_info import RunInfo
from vtrl.training.cli import parse_args
from vtrl.transforms import VTMuseTransform

from ..encoders.conftest import tiny_config
from ..vtrl.dense_reward import returns_vary, save_dense
from .kill import kill_after
from envs import PROPRIO_DIM

TASK = "LiftBottle"
HORIZON = envs.registry.BUILTIN_TASKS[TASK][2]  # 120 steps, then truncation
TINY = {"frames_per_batch": 128, "minibatch_size": 64, "parallel": False}  # 2 envs: 64 steps per rollout


def tiny_args(encoder: str, env_kwargs: dict, out, frames: int, **changes) -> Args:
    """256 frames = 2 rollouts, 8 gradient epochs, in a SerialEnv of 2."""
    return Args(task=TASK, encoder=encoder, out=str(out), frames=frames, image_size=env_kwargs["image_size"],
                tactile_shape=tuple(env_kwargs["tactile_shape"]), **{**TINY, **changes})


@pytest.fixture(scope="module")
def encoder(tiny_encoder) -> str:
    """The tiny Stage II encoder checkpoint of ``conftest.py`` (16-d features, every task)."""
    return tiny_encoder


@pytest.fixture
def vec_env(encoder, env_kwargs):
    vec = TorchRLVecEnv(make_rl_env(TASK, encoder, 2, env_kwargs, parallel=False))
    yield vec
    vec.close()


@pytest.fixture(scope="module")
def trained(encoder, env_kwargs, tmp_path_factory) -> Path:
    """The policy folder of a 256-frame recipe run (two episodes end, at frame 240)."""
    return sb3_baseline.main(tiny_args(encoder, env_kwargs, tmp_path_factory.mktemp("sb3") / "run", 256))


def single_env(encoder: str, env_kwargs: dict) -> TransformedEnv:
    """One env with the encoder's transform: what evaluation's ``PolicyActor`` observes (tests/vtrl/test_evaluation.py)."""
    return TransformedEnv(make_task_env(TASK, env_kwargs), VTMuseTransform.from_checkpoint(encoder, TASK))


def _split(obs: np.ndarray, feature_dim: int) -> dict[str, torch.Tensor]:
    """(*B, D) observation vectors -> the policy's observation keys."""
    obs = torch.as_tensor(obs)
    return {"vt_feature": obs[..., :feature_dim], "proprio": obs[..., feature_dim:]}


# --- the VecEnv contract ----------------------------------------------------------------------------------


def test_spaces_and_seeded_reset_match_the_evaluation_env(vec_env, encoder, env_kwargs):
    z = tiny_config().latent_dim
    assert vec_env.num_envs == 2 and vec_env.observation_dims == (z, PROPRIO_DIM)
    assert vec_env.observation_space.shape == (z + PROPRIO_DIM,) and vec_env.observation_space.dtype == np.float32
    assert vec_env.action_space.shape == (7,) and vec_env.action_space.dtype == np.float32
    assert (vec_env.action_space.low == -1).all() and (vec_env.action_space.high == 1).all()
    assert vec_env.seed(7) == [7, 8]
    obs = vec_env.reset()
    assert obs.shape == (2, z + PROPRIO_DIM) and obs.dtype == np.float32
    single = single_env(encoder, env_kwargs)  # what evaluation observes: env i got reset(seed=7 + i)
    for i, seed in enumerate((7, 8)):
        td = single.reset(seed=seed)
        np.testing.assert_array_equal(obs[i, z:], td["proprio"].numpy())
        np.testing.assert_allclose(obs[i, :z], td["vt_feature"].numpy(), atol=1e-5)  # batch of 2 vs 1
    vec_env.seed(7)
    np.testing.assert_array_equal(vec_env.reset(), obs)  # the seeds apply again
    assert not np.array_equal(vec_env.reset(), obs)  # used once: the next reset continues the generators


def test_step_truncates_at_the_horizon_and_resets_with_terminal_observation(vec_env, encoder, env_kwargs):
    z = tiny_config().latent_dim
    vec_env.seed(3)
    vec_env.reset()
    zeros = np.zeros((2, 7), dtype=np.float32)
    for _ in range(HORIZON - 1):
        obs, reward, done, infos = vec_env.step(zeros)
        assert not done.any() and infos == [{}, {}]
    obs, reward, done, infos = vec_env.step(zeros)
    assert reward.shape == (2,) and reward.dtype == np.float32 and done.dtype == bool
    assert done.all()
    single = single_env(encoder, env_kwargs)  # env 0's episode, replayed alone
    td = single.reset(seed=3)
    for _ in range(HORIZON):
        td = single.step(td.set("action", torch.zeros(7)))["next"]
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True and info["is_success"] is False
        assert info["episode"] == {"r": 0.0, "l": HORIZON}
        assert info["terminal_observation"].shape == (z + PROPRIO_DIM,)
        assert not np.array_equal(info["terminal_observation"], obs[i])  # obs[i] is the next episode's first
    np.testing.assert_array_equal(infos[0]["terminal_observation"][z:], td["proprio"].numpy())
    np.testing.assert_array_equal(obs[0, z:], single.reset()["proprio"].numpy())  # the generator's next state
    assert vec_env.env_is_wrapped(nn.Module) == [False, False]
    obs, reward, done, infos = vec_env.step(zeros)
    assert not done.any() and infos == [{}, {}]


def test_only_the_finished_env_resets(encoder, env_kwargs):
    """make_rl_env's stack with per-env horizons 3 and 5: each env restarts alone, the other keeps going
    (had env 1 restarted with env 0 at step 3, its episode would end at step 8, not 5)."""
    factories = [functools.partial(make_task_env, TASK, {**env_kwargs, "max_episode_steps": h}) for h in (3, 5)]
    transforms = Compose(VTMuseTransform.from_checkpoint(encoder, TASK), InitTracker(), RewardSum(), StepCounter())
    vec = TorchRLVecEnv(TransformedEnv(SerialEnv(2, factories), transforms))
    vec.reset()
    dones, lengths = [], []
    for _ in range(6):
        _, _, done, infos = vec.step(np.zeros((2, 7), dtype=np.float32))
        dones.append(done.tolist())
        lengths += [(i, info["episode"]["l"]) for i, info in enumerate(infos) if info]
    vec.close()
    assert dones == [[False, False], [False, False], [True, False], [False, False], [False, True], [True, False]]
    assert lengths == [(0, 3), (1, 5), (0, 3)]


def test_step_rejects_malformed_actions(vec_env):
    with pytest.raises(RuntimeError, match="call reset"):
        vec_env.step_wait()
    vec_env.reset()
    with pytest.raises(ValueError, match=r"shape \(2, 7\), found float32 \(2, 6\)"):
        vec_env.step_async(np.zeros((2, 6), dtype=np.float32))
    with pytest.raises(ValueError, match="float array"):
        vec_env.step_async(np.zeros((2, 7), dtype=np.int64))
    with pytest.raises(AttributeError, match="vec_env.env"):
        vec_env.get_attr("np_random")


# --- training and the policy ------------------------------------------------------------------------------


class _ActionSpy(TorchRLVecEnv):
    """Records the dtype, shape and range of the actions SB3 sends."""

    def __init__(self, env):
        super().__init__(env)
        self.seen: set[tuple[str, tuple[int, ...]]] = set()
        self.extremes = [np.inf, -np.inf]

    def step_async(self, actions: np.ndarray) -> None:
        self.seen.add((str(actions.dtype), actions.shape))
        self.extremes = [min(self.extremes[0], actions.min()), max(self.extremes[1], actions.max())]
        super().step_async(actions)


def test_trained_policy_round_trips_to_the_same_deterministic_actions(encoder, env_kwargs, tmp_path):
    z = tiny_config().latent_dim
    vec = _ActionSpy(make_rl_env(TASK, encoder, 2, env_kwargs, parallel=False))
    policy_kwargs = tiny_args(encoder, env_kwargs, tmp_path, 256).policy_kwargs()
    model = PPO("MlpPolicy", vec, n_steps=64, batch_size=64, policy_kwargs=sb3_policy_kwargs(policy_kwargs))
    model.learn(256)
    assert model.num_timesteps == 256
    assert vec.seen == {("float32", (2, 7))} and -1 <= vec.extremes[0] <= vec.extremes[1] <= 1  # clipped by SB3
    observations = [vec.reset()]  # (2, D) each
    for _ in range(3):
        observations.append(vec.step(np.random.default_rng(0).uniform(-1, 1, (2, 7)).astype(np.float32))[0])
    vec.close()
    observations.append(np.random.default_rng(1).normal(0.0, 3.0, (16, z + PROPRIO_DIM)).astype(np.float32))
    obs = np.concatenate(observations)  # (24, D)

    folder = SB3Policy.from_model(model, policy_kwargs).save_pretrained(tmp_path / "policy")
    loaded = SB3Policy.from_pretrained(folder)
    expected, _ = model.policy.predict(obs, deterministic=True)  # (24, 7), SB3's own clipped mean
    found = loaded.select_action(_split(obs, z))
    assert found.dtype == torch.float32 and found.shape == (24, 7)
    np.testing.assert_array_equal(found.numpy(), expected)
    one = loaded.select_action(_split(obs[0], z))  # one env step, as evaluation calls it
    assert one.shape == (7,)
    np.testing.assert_array_equal(one.numpy(), model.policy.predict(obs[0], deterministic=True)[0])
    for name, tensor in model.policy.state_dict().items():
        assert torch.equal(loaded.policy.state_dict()[name], tensor), name

    with torch.no_grad():
        loaded.policy.action_net.bias.fill_(5.0)  # a mean far outside the action bounds
    assert torch.equal(loaded.select_action(_split(obs[0], z)), torch.ones(7))


def test_train_writes_a_pickle_free_policy_folder_that_evaluation_can_run(trained, encoder, env_kwargs):
    out = trained.parent
    forwarded = out / "logs" / "sb3_ppo"  # the --logger's copy of SB3's scalars (TorchRL's CSV logger)
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file() and forwarded not in p.parents)
    assert files == ["checkpoint/config.json", "checkpoint/model.safetensors", "checkpoint/optimizer.json",
                     "checkpoint/optimizer.safetensors", "checkpoint/run.json", "checkpoint/trainer.json",
                     "episodes.csv", "logs/from_00000000/progress.csv", "policy/config.json",
                     "policy/model.safetensors", "policy/run.json", "run.json"]
    for path in out.rglob("*"):
        if path.is_file():
            head = path.read_bytes()[:2]
            assert head[:1] != b"\x80" and head != b"PK", f"{path} looks like a pickle / torch.save archive"
    assert json.loads((trained / "config.json").read_text())["kind"] == CHECKPOINT_KIND

    run = RunInfo.read(trained)
    assert run == RunInfo.read(out)  # the run folder's record and the policy's are the same
    assert run.stage == "sb3" and run.task == TASK and run.method == "sb3-ppo" and run.frames == 256
    assert run.encoder == str(Path(encoder).resolve()) and Path(run.encoder).is_absolute()
    assert run.env == env_kwargs and run.settings["reward_type"] == "sparse" and run.settings["num_envs"] == 2
    assert run.settings["frames_per_batch"] == 128 and run.settings["epochs"] == 4

    with open(out / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == EPISODE_COLUMNS
    assert [(r["frames"], r["env"], r["success"], float(r["return"]), r["length"]) for r in rows] == [
        ("240", "0", "0", 0.0, str(HORIZON)), ("240", "1", "0", 0.0, str(HORIZON))]
    with open(out / "logs" / "from_00000000" / "progress.csv", newline="") as f:
        progress = list(csv.DictReader(f))
    assert [int(r["time/total_timesteps"]) for r in progress] == [128, 256]
    # SB3 writes a row before each rollout's update: the second row holds the first update's 4 epochs.
    assert float(progress[-1]["train/n_updates"]) == 4
    for key, rows in {"time/total_timesteps": ["128,128.0", "256,256.0"], "train/n_updates": ["256,4.0"]}.items():
        assert (forwarded / "scalars" / f"{key}.csv").read_text().split() == rows, key

    policy = SB3Policy.from_pretrained(trained)
    assert policy.eval() is policy and not policy.policy.training
    stats = policy.policy.features_extractor.stats  # standardised inputs: the statistics of both rollouts
    assert float(stats.count) == 256 and stats.var[-PROPRIO_DIM:].max() < 1 and stats.mean.abs().max() > 0
    assert policy.observation_keys == OBSERVATION_KEYS and policy.env_transforms() == []
    env = single_env(run.encoder, run.env)  # what evaluation observes, from run.json
    td = env.reset(seed=100_000)
    policy.reset()
    action = policy.select_action({k: td[k] for k in policy.observation_keys})
    assert action.shape == (7,) and action.dtype == torch.float32 and action.abs().max() <= 1
    assert torch.equal(policy.select_action({k: td[k] for k in policy.observation_keys}), action)
    assert env.step(td.set("action", action))["next", "proprio"].shape == (PROPRIO_DIM,)


def test_evaluation_runs_the_policy_folder_deterministically(trained, tmp_path):
    first = evaluate(trained, episodes=1, workers=1)  # loads it by config.json's kind, builds the env from run.json
    assert first["method"] == "sb3-ppo" and first["episodes"][0]["length"] == HORIZON  # no success: truncated
    # On the dense reward the record carries the trajectory (tests/vtrl/dense_reward.py), so equal is a check.
    dense = save_dense(SB3Policy.from_pretrained(trained), tmp_path / "dense", RunInfo.read(trained))
    once = evaluate(dense, episodes=1, workers=1)
    assert returns_vary(once) and evaluate(dense, episodes=1, workers=1)["episodes"] == once["episodes"]


def test_a_corrupted_weights_file_gives_a_clear_error(trained, tmp_path):
    folder = shutil.copytree(trained, tmp_path / "policy")
    weights = folder / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[: weights.stat().st_size // 2])
    with pytest.raises(ValueError, match="corrupted or truncated"):
        SB3Policy.from_pretrained(folder)


def test_weights_that_do_not_fit_the_config_are_named(trained, tmp_path):
    folder = shutil.copytree(trained, tmp_path / "policy")
    ckpt = read_checkpoint(folder, CHECKPOINT_KIND)
    tensors = dict(ckpt.tensors)
    del tensors["action_net.bias"]
    tensors["value_net.weight"] = torch.zeros(1, 32)
    write_checkpoint(folder, CHECKPOINT_KIND, ckpt.config, tensors)
    named = r"missing \['action_net.bias'\].*'value_net.weight': \(\(1, 64\), \(1, 32\)\)"  # (expected, found)
    with pytest.raises(ValueError, match=named):
        SB3Policy.from_pretrained(folder)


def test_select_action_rejects_observations_of_another_encoder(trained):
    policy = SB3Policy.from_pretrained(trained)
    with pytest.raises(ValueError, match=r"vt_feature: expected shape \(\.\.\., 16\).*found \(8,\)"):
        policy.select_action({"vt_feature": torch.zeros(8), "proprio": torch.zeros(PROPRIO_DIM)})
    with pytest.raises(KeyError, match="lacks \\['vt_feature'\\]"):
        policy.select_action({"proprio": torch.zeros(PROPRIO_DIM)})


def test_the_presets_load_into_args_and_bad_settings_are_refused():
    required = ["--task", TASK, "--encoder", "e", "--out", "o", "--frames", "8"]
    quick = parse_args(Args, required)
    assert (quick.num_envs, quick.frames_per_batch, quick.minibatch_size, quick.epochs) == (2, 1024, 256, 4)
    assert quick.policy_kwargs() == {"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "activation_fn": "Tanh",
                                     "log_std_init": 0.0, "ortho_init": True, "standardize": True}
    paper = parse_args(Args, [*required, "--preset", "sb3_paper", "--lr", "1e-4"])
    assert (paper.num_envs, paper.frames_per_batch, paper.lr) == (16, 16384, 1e-4)
    with pytest.raises(ValueError, match="multiple of num_envs"):
        Args(task=TASK, encoder="e", out="o", frames=8, num_envs=3)
    with pytest.raises(ValueError, match="activation: expected one of"):
        Args(task=TASK, encoder="e", out="o", frames=8, activation="Softsign")


class Resumed(Exception):
    """Raised with the state a resumed run would start learning from."""


def state_at_learn(monkeypatch, args: Args) -> dict:
    """Run the recipe up to ``model.learn`` and return the state it would learn from (and the env seeds set)."""
    seeds = []
    seed = TorchRLVecEnv.seed

    def record_seed(self, s=None):
        seeds.append(s)
        return seed(self, s)

    def stop(model, *args, **kwargs):
        raise Resumed({"tensors": {k: v.clone() for k, v in model.policy.state_dict().items()},
                       "optimizer": model.policy.optimizer.state_dict(), "torch_rng": torch.get_rng_state(),
                       "numpy_rng": np.random.get_state(), "frames": model.num_timesteps,
                       "updates": model._n_updates, "seeds": seeds})

    with monkeypatch.context() as m:
        m.setattr(TorchRLVecEnv, "seed", record_seed)
        m.setattr(PPO, "learn", stop)
        with pytest.raises(Resumed) as stopped:
            sb3_baseline.main(args)
    return stopped.value.args[0]


@pytest.mark.timeout(900)
def test_a_killed_run_resumes_from_its_last_update(encoder, env_kwargs, tmp_path, monkeypatch):
    out, total = tmp_path / "run", 640
    command = [sys.executable, "-m", "recipes.sb3_baseline", "--task", TASK, "--encoder", encoder, "--out", str(out),
               "--frames", str(total), "--frames-per-batch", "128", "--minibatch-size", "64", "--no-parallel",
               "--image-size", str(env_kwargs["image_size"]), "--tactile-shape", *map(str, env_kwargs["tactile_shape"])]
    at_kill = kill_after(command, out, 256, timeout=500)  # a loaded machine imports slowly
    assert 256 <= at_kill["frames"] < total and at_kill["updates"] == at_kill["frames"] // 128 * 4
    saved = read_checkpoint(out / "checkpoint", CHECKPOINT_KIND).tensors

    # What the resumed run starts learning from is what the checkpoint saved: weights (the observation
    # statistics included), Adam's moments and step counts, torch's and numpy's RNG, the counters; and the
    # envs are reseeded at seed + frames (fresh initial conditions).
    start = state_at_learn(monkeypatch, tiny_args(encoder, env_kwargs, out, total))
    assert start["tensors"].keys() == saved.keys()
    for name, tensor in saved.items():
        assert torch.equal(start["tensors"][name], tensor), name
    optimizer = load_file(str(out / "checkpoint" / "optimizer.safetensors"))
    adam = start["optimizer"]["state"]
    assert adam and set(optimizer) == {f"state.{param}.{name}" for param, values in adam.items() for name in values}
    for key, tensor in optimizer.items():
        _, param, name = key.split(".", 2)
        assert torch.equal(adam[int(param)][name], tensor), key
    # Adam's steps: SB3's updates count epochs, each of 128 / 64 minibatches.
    assert all(float(p["step"]) == at_kill["updates"] * 2 for p in adam.values())
    assert torch.equal(start["torch_rng"], torch.tensor(at_kill["torch_rng"], dtype=torch.uint8))
    _, keys, pos, has_gauss, cached = start["numpy_rng"]
    assert [keys.tolist(), pos, has_gauss, cached] == at_kill["numpy_rng"]
    assert (start["frames"], start["updates"]) == (at_kill["frames"], at_kill["updates"])
    assert start["seeds"][-1] == 0 + at_kill["frames"]  # Args.seed 0

    policy = sb3_baseline.main(tiny_args(encoder, env_kwargs, out, total))  # the same command again
    run = RunInfo.read(out)
    assert run.resumed_at == at_kill["frames"] and run.frames == total == RunInfo.read(policy).frames
    ckpt = read_checkpoint(out / "checkpoint", CHECKPOINT_KIND)
    assert ckpt.trainer["frames"] == total and ckpt.trainer["updates"] == total // 128 * 4
    assert any(not torch.equal(saved[k], v) for k, v in ckpt.tensors.items())  # it went on learning
    for name, tensor in SB3Policy.from_pretrained(policy).policy.state_dict().items():
        assert torch.equal(ckpt.tensors[name], tensor), name  # the policy is the last checkpoint's
    with open(out / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    frames = [int(r["frames"]) for r in rows]
    assert frames == sorted(frames) and frames[-1] <= total
    assert (out / "logs" / f"from_{at_kill['frames']:08d}" / "progress.csv").exists()
    for path in out.rglob("*"):
        if path.is_file():
            assert path.read_bytes()[:1] != b"\x80", f"{path} looks like a pickle"
    assert not list(out.glob(".*tmp*"))  # atomic checkpoints leave nothing behind

    with pytest.raises(ValueError, match="other SB3 settings"):
        sb3_baseline.main(tiny_args(encoder, env_kwargs, out, total, lr=1e-3))
