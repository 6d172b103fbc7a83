"""Evaluation: fixed initial conditions, deterministic results whatever the number of workers, and the
policy actor that runs a policy's env transforms outside a TorchRL env."""

import json
import re

import gymnasium as gym
import numpy as np
import pytest
import torch
from torchrl.envs import GymEnv

import envs
from vtrl.bc import save_training_state
from vtrl.evaluation import EVAL_SEED_BASE, PolicyActor, evaluate, initial_conditions, load_policy, write_result
from vtrl.run_info import RunInfo

from ..policies.tiny_act import tiny_policy
from .dense_reward import dense, returns_vary


@pytest.fixture
def policy_dir(tmp_path):
    """A tiny ACT checkpoint evaluated on the dense reward (``dense_reward``: its records carry its actions)."""
    policy = tiny_policy("act-vision").eval()
    optimizer = policy.make_optimizer()
    run = dense(RunInfo(stage="bc", seed=0, settings={}, task="InsertHDMI", variant="act-vision"))
    return save_training_state(tmp_path / "checkpoint", policy, optimizer, run, {"step": 0})


def test_torchrl_reset_with_a_seed_is_the_gymnasium_reset():
    obs, _ = gym.make("vtrl/PullOutKey-v1").reset(seed=7)
    td = GymEnv("vtrl/PullOutKey-v1").reset(seed=7)
    for key in obs:
        np.testing.assert_array_equal(td[key].numpy(), obs[key], err_msg=key)


def test_initial_conditions_are_a_fixed_list():
    assert initial_conditions(3) == [EVAL_SEED_BASE, EVAL_SEED_BASE + 1, EVAL_SEED_BASE + 2]
    assert initial_conditions(2, base=5) == [5, 6]


def test_evaluation_is_deterministic_and_records_every_episode(policy_dir, tmp_path):
    first = evaluate(policy_dir, episodes=2, workers=1, videos=1, video_dir=tmp_path / "videos")
    assert first["task"] == "InsertHDMI" and first["method"] == "act-vision"
    assert first["seeds"] == initial_conditions(2) == [e["seed"] for e in first["episodes"]]
    assert all(1 <= e["length"] <= envs.registry.BUILTIN_TASKS["InsertHDMI"][2] for e in first["episodes"])
    assert (tmp_path / "videos" / first["videos"][0]).stat().st_size > 0
    assert returns_vary(first)  # the records carry the trajectories, so equal records mean equal actions
    again = evaluate(policy_dir, episodes=2, workers=1)
    assert again["episodes"] == first["episodes"]


@pytest.mark.slow
def test_two_workers_give_the_same_records(policy_dir):
    one = evaluate(policy_dir, episodes=3, workers=1)
    two = evaluate(policy_dir, episodes=3, workers=2)
    assert returns_vary(one) and one["episodes"] == two["episodes"]


def test_each_record_is_the_direct_episode_of_its_seed_and_the_result_says_what_ran(policy_dir):
    """On another task than the policy's and other seeds: each record equals the episode loop run directly on that
    task's env from that seed; the result names the task, the seeds, the checkpoint and how the policy executed."""
    result = evaluate(policy_dir, task="PullOutKey", episodes=2, workers=1, seed_base=7)
    assert result["task"] == "PullOutKey" and result["seeds"] == [7, 8] and result["videos"] == []
    assert result["checkpoint"] == str(policy_dir.resolve()) and result["execution_override"] is None
    assert result["execution"] == load_policy(policy_dir).execution()
    env = envs.make_env("PullOutKey", **RunInfo.read(policy_dir).env)
    actor = PolicyActor(load_policy(policy_dir), "PullOutKey")
    assert result["episodes"] == [envs.run_episode(env, actor, s, reset=actor.reset).record() for s in (7, 8)]
    assert returns_vary(result)


def test_the_workers_run_the_policy_as_asked(policy_dir, monkeypatch):
    """``amp``, ``tf32`` and ``execution`` reach the worker's episodes: the record equals the episode loop run
    directly with the policy executing one action per chunk under bfloat16, and differs when either is left out;
    the worker sets TF32 as asked (one worker: this process)."""
    import vtrl.evaluation

    from vtrl.policies import Execution

    tf32 = []
    monkeypatch.setattr(vtrl.evaluation, "set_tf32", tf32.append)
    execution = Execution(n_action_steps=1)
    result = evaluate(policy_dir, episodes=1, workers=1, amp="bf16", tf32=True, execution=execution)
    assert tf32 == [True] and result["execution_override"] == {"n_action_steps": 1}
    assert result["execution"] == {"n_action_steps": 1, "temporal_ensembling": False}
    env = envs.make_env("InsertHDMI", **RunInfo.read(policy_dir).env)
    actor = PolicyActor(load_policy(policy_dir, execution), "InsertHDMI", amp="bf16")
    assert result["episodes"] == [envs.run_episode(env, actor, EVAL_SEED_BASE, reset=actor.reset).record()]
    assert returns_vary(result)
    for left_out in ({"amp": "none"}, {"execution": None}):
        other = evaluate(policy_dir, episodes=1, workers=1, **{"amp": "bf16", "execution": execution, **left_out})
        assert other["episodes"] != result["episodes"], left_out


def test_the_defaults_are_the_papers_hundred_episodes_on_two_workers_of_one_thread_no_tf32(policy_dir, monkeypatch):
    """``evaluate(policy)`` alone: the paper's 100 initial conditions from ``EVAL_SEED_BASE``, split over two worker
    processes (both cores), each on one torch thread, TF32 off. The workers are stand-ins that record their
    arguments, so no episode runs."""
    import vtrl.evaluation

    pools, calls = [], []

    class Pool:
        def __init__(self, workers):
            pools.append(workers)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def map(self, job, chunks):
            return map(job, chunks)

    def worker(policy_dir, task, seeds, **settings):
        calls.append((seeds, settings))
        return [{"seed": s} for s in seeds]

    monkeypatch.setattr(vtrl.evaluation, "worker_pool", Pool)
    monkeypatch.setattr(vtrl.evaluation, "_evaluate_seeds", worker)
    result = evaluate(policy_dir)
    assert result["seeds"] == initial_conditions(100) and [e["seed"] for e in result["episodes"]] == result["seeds"]
    assert pools == [2] and [seeds for seeds, _ in calls] == [result["seeds"][0::2], result["seeds"][1::2]]
    assert all(settings["threads"] == 1 and settings["tf32"] is False for _, settings in calls)


def test_an_encoder_checkpoint_is_refused_as_a_policy_naming_the_kinds(tmp_path):
    from encoders import Stage2Model, save_model

    from ..encoders.conftest import tiny_config as tiny_encoder_config

    cfg = tiny_encoder_config()
    encoder = save_model(tmp_path / "encoder", Stage2Model(cfg), cfg, 2, tasks=list(envs.TASKS))
    with pytest.raises(ValueError, match=f"^{re.escape(str(encoder))}: expected a policy of kind act or residual or "
                                         "sb3-ppo, found 'vt-muse-stage2': pass the policy of a bc, rl or sb3 run$"):
        load_policy(encoder)


def test_a_policy_without_action_chunks_refuses_an_execution_override_only(tmp_path):
    """An SB3 policy acts one action per step: asked to execute chunks otherwise it is refused, with the reason and
    the fix; without an override (or an empty one) it loads, in ``eval()`` mode."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    from vtrl.policies import Execution
    from vtrl.rl.sb3_policy import SB3Policy, sb3_policy_kwargs

    kwargs = {"net_arch": [4], "activation_fn": "Tanh"}
    net = ActorCriticPolicy(gym.spaces.Box(-np.inf, np.inf, (3,)), gym.spaces.Box(-1, 1, (2,)), lambda _: 0.0,
                            **sb3_policy_kwargs(kwargs))
    folder = SB3Policy(net, ["proprio"], [3], kwargs).save_pretrained(tmp_path / "policy")
    for execution in (Execution(n_action_steps=1), Execution(temporal_ensembling=True)):
        with pytest.raises(ValueError, match=f"^{re.escape(str(folder))}: a 'sb3-ppo' policy acts one action per step, "
                                             "without action chunks, so n_action_steps and temporal ensembling do not "
                                             r"apply to it \(act and residual policies only\): leave them out for "
                                             "this policy$"):
            load_policy(folder, execution)
    for execution in (None, Execution()):
        policy = load_policy(folder, execution)
        assert isinstance(policy, SB3Policy) and not policy.training


def test_a_result_is_written_as_json_where_asked_and_nothing_else(tmp_path):
    record = {"task": "InsertHDMI", "method": "act-vision", "seeds": [7], "episodes": [{"seed": 7, "success": True}]}
    path = write_result(record, tmp_path / "result.json")
    assert path == tmp_path / "result.json" and json.loads(path.read_text()) == record
    assert list(tmp_path.iterdir()) == [path]  # written atomically: no temporary file left beside it


def test_the_actor_moves_the_policy_to_its_device():
    """The meta device stands in for a GPU: the policy's weights and buffers go where the actor runs."""
    actor = PolicyActor(tiny_policy("act-vision").eval(), "InsertHDMI", device="meta")
    assert actor.device == torch.device("meta")
    assert {t.device.type for t in (*actor.policy.parameters(), *actor.policy.buffers())} == {"meta"}


def test_the_actor_is_reset_at_each_episode_start(policy_dir, monkeypatch):
    """A policy's episode state (its chunk queue, its ensembler's history, the VT-MUSE transform's frames) must not
    carry over: the worker resets the actor after each ``env.reset`` and before the episode's first action."""
    events = []
    reset, call = PolicyActor.reset, PolicyActor.__call__
    monkeypatch.setattr(PolicyActor, "reset", lambda self: events.append("reset") or reset(self))
    monkeypatch.setattr(PolicyActor, "__call__", lambda self, obs: events.append("act") or call(self, obs))
    result = evaluate(policy_dir, episodes=2, workers=1)
    first, second = (e["length"] for e in result["episodes"])
    assert events == ["reset", *["act"] * first, "reset", *["act"] * second]


def test_videos_need_a_folder(policy_dir):
    with pytest.raises(ValueError, match="^videos > 0 needs a video_dir$"):
        evaluate(policy_dir, episodes=1, workers=1, videos=1)


def test_vt_muse_policies_read_the_transform_feature(tmp_path, monkeypatch):
    """Every step, the policy's ``vt_feature`` is the encoder's offline ``encode`` of the window of the episode's
    frames ending at that step, bit for bit (the streaming transform inside evaluation equals the offline path)."""
    from encoders import Stage2Model, load_encoder, save_model
    from vtrl.policies import ACTPolicy
    from vtrl.transforms.vt_muse import encoder_task_id

    from ..encoders.conftest import tiny_config as tiny_encoder_config
    from ..transforms.test_vt_muse import FRAME_KEYS, offline_features

    cfg = tiny_encoder_config()  # 16 px camera, 8x8 tactile, 16-d features
    torch.manual_seed(0)
    encoder = save_model(tmp_path / "encoder", Stage2Model(cfg), cfg, 2, tasks=list(envs.TASKS))
    policy = tiny_policy("act-vt-muse", vt_feature_dim=cfg.latent_dim).eval()
    run = RunInfo(stage="bc", seed=0, settings={}, task="InsertHDMI", variant="act-vt-muse", encoder=str(encoder),
                  env={"image_size": cfg.image_size, "tactile_shape": list(cfg.tactile_size)})
    ckpt = save_training_state(tmp_path / "policy", policy, policy.make_optimizer(), run, {"step": 0})
    frames, features = [], []
    observe, select = PolicyActor.observe, ACTPolicy.select_action
    monkeypatch.setattr(PolicyActor, "observe", lambda self, obs: frames.append(obs) or observe(self, obs))
    monkeypatch.setattr(ACTPolicy, "select_action",
                        lambda self, obs: features.append(obs["vt_feature"].clone()) or select(self, obs))
    first = evaluate(ckpt, episodes=1, workers=1)  # one worker: in this process
    assert first["method"] == "act-vt-muse" and len(features) == first["episodes"][0]["length"] == len(frames)
    recorded = {k: torch.stack([torch.as_tensor(f[k]) for f in frames])[None] for k in FRAME_KEYS}  # (1, T, ...)
    task = torch.tensor([encoder_task_id(encoder, "InsertHDMI")])
    expected = offline_features(load_encoder(encoder), recorded, task)[0]  # (T, Z)
    assert torch.equal(torch.stack(features), expected)


def test_the_actor_observes_what_the_torchrl_env_stack_gives(tmp_path):
    """A residual policy reads ``vt_feature`` and ``base_action`` from env transforms. Outside a TorchRL env
    (``PolicyActor``, on ``envs.make_env``) they equal, bit for bit and step by step, those of the
    ``TransformedEnv`` that RL trains in, through two re-plans of the base policy's chunks."""
    from encoders import Stage2Model, save_model
    from torchrl.envs import Compose, TransformedEnv
    from torchrl.envs.utils import step_mdp

    from vtrl.rl import ResidualAgent, ResidualPolicy, make_task_env
    from vtrl.transforms import VTMuseTransform

    from ..encoders.conftest import tiny_config as tiny_encoder_config

    cfg = tiny_encoder_config()
    torch.manual_seed(0)
    encoder = str(save_model(tmp_path / "encoder", Stage2Model(cfg), cfg, 2, tasks=list(envs.TASKS)))
    base = tiny_policy("act-vt-muse", vt_feature_dim=cfg.latent_dim).eval()
    agent = ResidualAgent.for_base(base, vt_feature_dim=cfg.latent_dim)
    torch.nn.init.normal_(agent.actor_net.mlp[-1].weight)  # a residual that moves the action off the base
    policy = ResidualPolicy(base, agent).eval()
    env_kwargs = {"image_size": cfg.image_size, "tactile_shape": list(cfg.tactile_size)}
    actor = PolicyActor(policy, "PullOutKey", encoder)
    env = envs.make_env("PullOutKey", **env_kwargs)
    stack = TransformedEnv(make_task_env("PullOutKey", env_kwargs),
                           Compose(VTMuseTransform.from_checkpoint(encoder, "PullOutKey"), *policy.env_transforms()))
    obs, _ = env.reset(seed=4)
    actor.reset()
    td = stack.reset(seed=4)
    for _ in range(12):  # the tiny base executes chunks of 5
        seen = actor.observe(obs)
        for key in policy.observation_keys:
            assert torch.equal(seen[key], td[key]), key
        action = policy.select_action({k: td[k] for k in policy.observation_keys})
        assert not torch.equal(action, td["base_action"])
        obs, *_ = env.step(action.numpy())
        td = step_mdp(stack.step(td.set("action", action)))
