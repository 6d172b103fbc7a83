"""The residual policy: it is the BC policy at initialisation, its base actions are ACT's own, and it saves
and loads exactly (no pickle)."""

import functools
import re

import pytest
import torch
from torch import nn
from torchrl.envs import SerialEnv, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from encoders.checkpoint import write_checkpoint
from vtrl.evaluation import evaluate, load_policy
from vtrl.policies import ACTPolicy
from vtrl.rl import ResidualAgent, ResidualConfig, ResidualPolicy, make_rl_env
from vtrl.rl.env import make_task_env
from vtrl.rl.residual import BASE_FOLDER, CHECKPOINT_KIND, OBSERVATION_KEYS
from vtrl.run_info import RunInfo
from vtrl.transforms import BaseActionTransform
from vtrl.transforms.episode_state import EpisodeStateTransform

from ..vtrl.dense_reward import returns_vary, save_dense
from ..policies.tiny_act import tiny_policy
from .conftest import TASK
from envs import PROPRIO_DIM


def _env(bc_dir, tiny_encoder, env_kwargs, num_envs=2):
    base = ACTPolicy.from_pretrained(bc_dir)
    return make_rl_env(TASK, tiny_encoder, num_envs, env_kwargs, base=base, parallel=False), base


def test_at_initialisation_the_action_is_the_base_action(bc_dir, tiny_encoder, env_kwargs):
    env, base = _env(bc_dir, tiny_encoder, env_kwargs)
    agent = ResidualAgent.for_base(base, vt_feature_dim=16)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.rollout(12, agent.policy, break_when_any_done=False)
    assert torch.equal(td["action"], td["base_action"])
    assert td["base_action"].abs().max() > 0  # a real action, not a zero placeholder
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        td = env.rollout(12, agent.policy, break_when_any_done=False)
    expected = (td["base_action"] + 0.1 * td["residual"]).clamp(-1, 1)
    torch.testing.assert_close(td["action"], expected, rtol=0, atol=0)
    assert 0 < (td["action"] - td["base_action"]).abs().max() < 0.1  # explores around the base, close to it
    std = td["scale"][0, 0]
    torch.testing.assert_close(std, torch.full((7,), torch.tensor(-2.0).exp().item()))


def test_base_actions_are_what_act_selects_step_by_step(bc_dir, tiny_encoder, env_kwargs):
    env, base = _env(bc_dir, tiny_encoder, env_kwargs, num_envs=1)
    td = env.rollout(13, break_when_any_done=False)  # random actions; chunks of 5: re-plans at steps 5, 10
    reference = ACTPolicy.from_pretrained(bc_dir)
    reference.reset()
    for t in range(13):
        obs = {k: td[0, t][k] for k in reference.observation_keys}
        torch.testing.assert_close(td[0, t]["base_action"], reference.select_action(obs).clamp(-1, 1),
                                   rtol=0, atol=1e-6)


def test_an_env_that_resets_alone_replans_alone(bc_dir, tiny_encoder, env_kwargs):
    env, base = _env(bc_dir, tiny_encoder, env_kwargs)
    transform = next(t for t in env.transform if isinstance(t, BaseActionTransform))
    td = env.reset()
    for _ in range(3):
        td = step_mdp(env.step(td.set("action", env.action_spec.rand())))
    before = transform.index.clone()
    chunk_1 = transform.chunk[1].clone()
    assert before.tolist() == [3, 3]
    out = env.reset(td.clone().set("_reset", torch.tensor([[True], [False]])))
    assert transform.index.tolist() == [0, 3]
    assert torch.equal(transform.chunk[1], chunk_1)  # env 1 keeps its chunk
    obs = {k: out[0][k] for k in base.observation_keys}
    torch.testing.assert_close(out[0]["base_action"], base.predict_chunk(obs)[0].clamp(-1, 1), rtol=0, atol=1e-6)
    nxt = env.step(out.set("action", env.action_spec.rand()))["next"]
    assert torch.equal(nxt[1]["base_action"], chunk_1[4])  # env 1 goes on with its chunk's next action
    assert torch.equal(nxt[0]["base_action"], transform.chunk[0, 1])


def test_a_cloned_residual_env_transform_leaves_the_training_env_alone(bc_dir, tiny_encoder, env_kwargs):
    """``TransformedEnv(eval_env, train_env.transform.clone())`` on the residual env (VT-MUSE features, base
    actions): stepping the eval env changes none of the training env's features or base actions (against
    a twin training env that no eval env ran beside)."""
    actions = torch.rand(7, 2, 7, generator=torch.Generator().manual_seed(0)) * 2 - 1  # (T, B, A)

    def steps(env, td, ts):
        out = []
        for t in ts:
            td = env.step(td.set("action", actions[t]))
            out.append(td["next"].select("vt_feature", "base_action").clone())
            td = step_mdp(td)
        return td, out

    (train, _), (twin, _) = _env(bc_dir, tiny_encoder, env_kwargs), _env(bc_dir, tiny_encoder, env_kwargs)
    train.set_seed(0), twin.set_seed(0)
    td, first = steps(train, train.reset(), range(3))
    eval_env = TransformedEnv(SerialEnv(2, functools.partial(make_task_env, TASK, env_kwargs)), train.transform.clone())
    assert all(getattr(t, name) is None for t in eval_env.transform if isinstance(t, EpisodeStateTransform)
               for name in t.STATE)
    eval_env.rollout(4)
    _, second = steps(train, td, range(3, 7))
    _, reference = steps(twin, twin.reset(), range(7))
    for got, expected in zip(first + second, reference):
        assert torch.equal(got["vt_feature"], expected["vt_feature"])
        assert torch.equal(got["base_action"], expected["base_action"])
    for env in (train, twin, eval_env):
        env.close()


def test_the_base_must_execute_chunks():
    with pytest.raises(ValueError, match="temporal_ensembling"):
        BaseActionTransform(tiny_policy("act-vision", temporal_ensembling=True))


def test_input_statistics_merge_like_one_pass():
    agent = ResidualAgent(ResidualConfig(vt_feature_dim=3, proprio_dim=2, action_dim=2, hidden_sizes=(8,)))
    g = torch.Generator().manual_seed(0)
    batches = [(torch.randn(n, 3, generator=g) * 4 + 1, torch.randn(n, 2, generator=g) - 3) for n in (5, 17, 40)]
    for vt, proprio in batches:
        agent.actor_net.inputs.update(vt, proprio)
    x = torch.cat([torch.cat(b, dim=-1) for b in batches]).double()  # (62, 5)
    inputs = agent.actor_net.inputs
    torch.testing.assert_close(inputs.mean.double(), x.mean(0), rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(inputs.var.double(), x.var(0, unbiased=False), rtol=1e-5, atol=1e-6)
    assert inputs.count.item() == 62
    assert agent.critic_net.inputs is inputs  # the critic reads the same normalisation


def test_residual_policy_round_trip_is_exact(bc_dir, tmp_path):
    base = ACTPolicy.from_pretrained(bc_dir)
    agent = ResidualAgent.for_base(base, vt_feature_dim=16)
    with torch.no_grad():
        for p in agent.parameters():
            p.add_(torch.randn_like(p) * 0.1)
    agent.actor_net.inputs.update(torch.randn(10, 16), torch.randn(10, PROPRIO_DIM))
    folder = ResidualPolicy(base, agent).save_pretrained(tmp_path / "policy")
    assert sorted(p.name for p in folder.iterdir()) == [BASE_FOLDER, "config.json", "model.safetensors"]
    loaded = load_policy(folder)
    assert isinstance(loaded, ResidualPolicy)
    for name, tensor in agent.tensors().items():
        assert torch.equal(loaded.agent.tensors()[name], tensor), name
    obs = {"vt_feature": torch.randn(16), "proprio": torch.randn(PROPRIO_DIM), "base_action": torch.rand(7) * 2 - 1}
    assert torch.equal(loaded.select_action(obs), ResidualPolicy(base, agent).select_action(obs))
    assert not torch.equal(loaded.select_action(obs), obs["base_action"])


def test_a_corrupted_residual_checkpoint_is_refused(bc_dir, tmp_path):
    base = ACTPolicy.from_pretrained(bc_dir)
    folder = ResidualPolicy(base, ResidualAgent.for_base(base, vt_feature_dim=16)).save_pretrained(tmp_path / "p")
    weights = folder / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:100])
    with pytest.raises(ValueError, match=r"model.safetensors is corrupted or truncated: sha256 expected"):
        ResidualPolicy.from_pretrained(folder)


def test_weights_that_do_not_fit_their_config_are_refused_naming_the_checkpoint(bc_dir, tmp_path):
    base = ACTPolicy.from_pretrained(bc_dir)
    agent = ResidualAgent.for_base(base, vt_feature_dim=16)
    tensors = agent.tensors()
    del tensors["critic.0.bias"]
    folder = write_checkpoint(tmp_path / "p", CHECKPOINT_KIND, agent.config.to_dict(), tensors,
                              beside=[lambda tmp: base.save_pretrained(tmp / BASE_FOLDER)])
    with pytest.raises(ValueError, match=rf"^{re.escape(str(folder))}: the weights do not fit the residual agent"):
        ResidualPolicy.from_pretrained(folder)


def test_missing_observations_are_named(bc_dir):
    base = ACTPolicy.from_pretrained(bc_dir)
    policy = ResidualPolicy(base, ResidualAgent.for_base(base, vt_feature_dim=16))
    with pytest.raises(KeyError, match="base_action"):
        policy.select_action({"vt_feature": torch.zeros(16), "proprio": torch.zeros(PROPRIO_DIM)})


def test_untrained_residual_evaluates_exactly_as_its_bc_policy(bc_dir, tmp_path):
    """On the dense reward (``tests/vtrl/dense_reward.py``: the records carry the trajectories), the untrained
    residual's records equal its BC policy's, and a residual that moves the action changes them."""
    base = ACTPolicy.from_pretrained(bc_dir)
    run = RunInfo.read(bc_dir)
    bc = evaluate(save_dense(base, tmp_path / "bc", run), episodes=1, workers=1)
    agent = ResidualAgent.for_base(base, vt_feature_dim=16)
    tuned = evaluate(save_dense(ResidualPolicy(base, agent), tmp_path / "p", run), episodes=1, workers=1)
    assert returns_vary(bc)
    assert tuned["seeds"] == bc["seeds"] and tuned["episodes"] == bc["episodes"]
    torch.nn.init.normal_(agent.actor_net.mlp[-1].weight, std=0.1)
    moved = evaluate(save_dense(ResidualPolicy(base, agent), tmp_path / "moved", run), episodes=1, workers=1)
    assert moved["episodes"] != bc["episodes"]


def _small_agent(**changes) -> ResidualAgent:
    torch.manual_seed(0)
    return ResidualAgent(ResidualConfig(**{"hidden_sizes": (8,), "vt_feature_dim": 3, "proprio_dim": 2,
                                           "action_dim": 4, **changes}))


def test_the_action_is_the_base_plus_the_scaled_residual_clipped_to_the_box():
    combine = _small_agent(residual_scale=0.5).policy.module[1].module  # (a_base, r) -> action
    base = torch.tensor([[0.9, -0.9, 0.2, -1.0]])
    residual = torch.tensor([[1.0, -1.0, 3.0, -4.0]])  # sums 1.4, -1.4, 1.7, -3.0: every one clipped but none
    expected = torch.tensor([[1.0, -1.0, 1.0, -1.0]])
    assert torch.equal(combine(base, residual), expected)
    base, inside = torch.tensor([[0.2, -0.3, 0.0, 0.1]]), torch.tensor([[0.5, -0.4, 0.1, 0.6]])
    torch.testing.assert_close(combine(base, inside), base + 0.5 * inside, rtol=0, atol=0)


def test_the_statistics_fold_in_batches_of_any_shape_and_normalise_actor_and_critic_inputs():
    from tensordict import TensorDict

    agent = _small_agent()
    vt, proprio = torch.randn(2, 5, 3) * 4 + 1, torch.randn(2, 5, 2) * 0.5 - 2  # (envs, T, *): a collected batch
    agent.update_statistics(TensorDict({"vt_feature": vt, "proprio": proprio}, batch_size=[2, 5]))
    states = torch.cat([vt, proprio], -1).reshape(10, 5).double()
    inputs = agent.actor_net.inputs
    torch.testing.assert_close(inputs.mean.double(), states.mean(0), rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(inputs.var.double(), states.var(0, unbiased=False), rtol=1e-6, atol=1e-6)
    assert agent.critic_net.inputs is inputs  # one normaliser for both
    # The critic is its MLP on the normalised state (clipped to +-10) and the base action as it is.
    x_vt, x_p, base = torch.randn(6, 3) * 4 + 1, torch.randn(6, 2), torch.rand(6, 4) * 2 - 1
    x_p[0], x_p[1] = 1e3, -1e3  # far outside the statistics: clipped, above and below
    state = (torch.cat([x_vt, x_p], -1) - inputs.mean) / (inputs.var + 1e-8).sqrt()
    expected = agent.critic_net.mlp(torch.cat([state.clamp(-10, 10), base], -1))
    torch.testing.assert_close(agent.critic_net(x_vt, x_p, base), expected, rtol=0, atol=0)


def test_load_tensors_names_what_does_not_fit():
    agent = _small_agent()
    tensors = agent.tensors()
    del tensors["critic.0.bias"]
    with pytest.raises(ValueError, match=r"^the checkpoint: the weights do not fit the residual agent its config "
                                         r"describes; missing \['critic.0.bias'\]"):
        agent.load_tensors(tensors)
    with pytest.raises(ValueError, match=r"^x.safetensors: the weights do not fit"):
        agent.load_tensors(tensors, "x.safetensors")
    other = _small_agent(hidden_sizes=(8,))
    other.load_tensors({k: v + 1 for k, v in agent.tensors().items()})
    assert all(torch.equal(v, agent.tensors()[k] + 1) for k, v in other.tensors().items())


def test_the_config_refuses_empty_or_zero_widths_and_a_scale_that_is_not_positive():
    for widths in ((), (8, 0)):
        with pytest.raises(ValueError, match=rf"^hidden_sizes must be positive widths, got {re.escape(str(widths))}$"):
            ResidualConfig(hidden_sizes=widths)
    for scale in (0.0, -0.1):
        with pytest.raises(ValueError, match=rf"^residual_scale must be > 0, got {scale}$"):
            ResidualConfig(residual_scale=scale)
    config = ResidualConfig(hidden_sizes=[1, 2], residual_scale=1e-6, vt_feature_dim=3, proprio_dim=2, action_dim=4)
    assert config.hidden_sizes == (1, 2) and config.input_dim == 9  # the smallest valid ones
    assert config.to_dict()["hidden_sizes"] == [1, 2] and ResidualConfig(**config.to_dict()) == config


def test_the_networks_have_the_configured_widths_and_the_actor_starts_at_zero_with_its_sigma():
    agent = _small_agent(hidden_sizes=(8, 5), log_std_init=-1.5)
    for mlp, out in ((agent.actor_net.mlp, 4), (agent.critic_net.mlp, 1)):
        layers = list(mlp)
        assert [tuple(m.weight.shape) for m in layers if isinstance(m, nn.Linear)] == [(8, 9), (5, 8), (out, 5)]
        assert [type(m) for m in layers if not isinstance(m, nn.Linear)] == [nn.Tanh, nn.Tanh]
    assert not agent.actor_net.mlp[-1].weight.any() and not agent.actor_net.mlp[-1].bias.any()
    assert agent.critic_net.mlp[-1].weight.any()  # the critic starts random
    loc, scale = agent.actor_net(torch.randn(6, 3), torch.randn(6, 2), torch.rand(6, 4) * 2 - 1)
    assert not loc.any() and torch.equal(scale, torch.tensor(-1.5).exp().expand(6, 4))


def test_an_agent_for_a_base_takes_its_sizes_and_the_given_settings():
    base = tiny_policy("act-vt-muse", proprio_dim=5, action_dim=3)  # its vt_feature_dim: 24
    config = ResidualAgent.for_base(base).config
    assert (config.vt_feature_dim, config.proprio_dim, config.action_dim) == (24, 5, 3)
    assert config.hidden_sizes == ResidualConfig().hidden_sizes
    config = ResidualAgent.for_base(base, ResidualConfig(hidden_sizes=(8,), residual_scale=0.3), 16).config
    assert (config.vt_feature_dim, config.proprio_dim, config.action_dim) == (16, 5, 3)
    assert config.hidden_sizes == (8,) and config.residual_scale == 0.3


def test_the_actor_samples_the_residual_with_its_log_prob_and_the_critic_writes_the_value():
    """What PPO reads: ``residual`` ~ N(loc, scale), its log-prob under that Gaussian in ``residual_log_prob``
    (summed over the action's dimensions), ``action`` the base plus the scaled residual, ``state_value``."""
    from tensordict import TensorDict

    agent = _small_agent(residual_scale=0.5)
    torch.nn.init.normal_(agent.actor_net.mlp[-1].weight)  # a state-dependent mean
    obs = TensorDict({"vt_feature": torch.randn(6, 3), "proprio": torch.randn(6, 2),
                      "base_action": torch.rand(6, 4) - 0.5}, batch_size=[6])
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        td = agent.policy(obs.clone())
        value = agent.critic(obs.clone())["state_value"]
    loc, scale = agent.actor_net(obs["vt_feature"], obs["proprio"], obs["base_action"])
    assert torch.equal(td["loc"], loc) and torch.equal(td["scale"], scale) and not torch.equal(td["residual"], loc)
    expected = torch.distributions.Normal(loc, scale).log_prob(td["residual"]).sum(-1)
    torch.testing.assert_close(td["residual_log_prob"], expected)
    assert torch.equal(td["action"], (obs["base_action"] + 0.5 * td["residual"]).clamp(-1, 1))
    assert value.shape == (6, 1) and torch.equal(value, agent.critic_net(*(obs[k] for k in OBSERVATION_KEYS)))


def test_the_base_is_frozen_executes_as_asked_and_temporal_ensembling_is_refused():
    from vtrl.policies import Execution

    base = tiny_policy("act-vt-muse", vt_feature_dim=16)
    policy = ResidualPolicy(base, ResidualAgent.for_base(base, vt_feature_dim=16))
    assert not any(p.requires_grad for p in policy.base.parameters())  # the base is frozen
    assert policy.with_execution(Execution(n_action_steps=2)) is policy
    assert policy.execution() == base.execution() == {"n_action_steps": 2, "temporal_ensembling": False}
    with pytest.raises(ValueError, match=r"^temporal ensembling: an RL-tuned policy's base runs in "
                                         r"BaseActionTransform, which executes action chunks; choose its execution "
                                         r"with n_action_steps instead$"):
        policy.with_execution(Execution(n_action_steps=1, temporal_ensembling=True))
    assert policy.execution()["temporal_ensembling"] is False
