"""One PPO update (``recipes.rl.Learner.update``) against a direct computation: GAE's advantages and value
targets, the clipped objective, the clipped value loss and the entropy bonus, the clipped gradient step, the
reward scaling, the minibatch epochs and when a batch enters the input statistics. A tiny agent on a made-up
batch: milliseconds, no env."""

import copy

import pytest
import torch
import torch.nn.functional as F
from tensordict import TensorDict
from torch.distributions import Normal
from torchrl.envs.utils import ExplorationType, set_exploration_type

from recipes import rl
from vtrl.rl.residual import LOG_PROB_KEY, OBSERVATION_KEYS, RESIDUAL_KEY, ResidualAgent, ResidualConfig
from vtrl.rl.return_scaler import ReturnScaler

E, T = 2, 8  # envs, steps: a batch of 16 frames


def make_args(**kw) -> rl.Args:
    values = dict(policy="p", out="o", frames=E * T, num_envs=E, frames_per_batch=E * T, minibatch_size=E * T,
                  epochs=1, lr=1e-2, gamma=0.9, gae_lambda=0.8, clip_epsilon=0.15, critic_coeff=0.7,
                  entropy_coeff=0.03, max_grad_norm=0.05, hidden_sizes=(8,))
    return rl.Args(**{**values, **kw})


def make_agent() -> ResidualAgent:
    torch.manual_seed(0)
    agent = ResidualAgent(ResidualConfig(hidden_sizes=(8,), log_std_init=-1.0, vt_feature_dim=3, proprio_dim=2,
                                         action_dim=2))
    torch.nn.init.normal_(agent.actor_net.mlp[-1].weight, std=0.5)  # a residual mean that varies with the state
    return agent


def make_batch(agent: ResidualAgent, first: bool = False, T: int = T) -> TensorDict:
    """A collected batch (E, T): observations, the actor's sampled residuals and log-probs (shifted, so that some
    ratios leave the clip range; ``first``: of the actor with this batch in its statistics, as the zero-initialised
    actor's were), rewards, episode ends (env 0 terminates at t=3, env 1 is truncated at t=5)."""
    g = torch.Generator().manual_seed(1)
    obs = lambda: {"vt_feature": torch.randn(E, T, 3, generator=g) * 2 + 1,  # noqa: E731
                   "proprio": torch.randn(E, T, 2, generator=g) - 3,
                   "base_action": torch.rand(E, T, 2, generator=g) * 2 - 1}
    data = TensorDict(obs(), batch_size=[E, T])
    actor = copy.deepcopy(agent)
    if first:
        actor.update_statistics(data)
    # Sampled, whatever the process-wide exploration type is: the actor's default is its mode, at which the
    # log-prob's gradient in the mean is exactly zero and the step on the actor's weights Adam's noise.
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        actor.actor(data)  # residual, residual_log_prob
    assert not torch.equal(data[RESIDUAL_KEY], data["loc"])  # drawn, not the mean
    data[LOG_PROB_KEY] = data[LOG_PROB_KEY] + 0.2 * torch.randn(E, T, generator=g)
    terminated = torch.zeros(E, T, 1, dtype=torch.bool)
    terminated[0, 3] = True
    done = terminated.clone()
    done[1, 5] = True
    data["next"] = TensorDict({**obs(), "reward": torch.randn(E, T, 1, generator=g), "done": done,
                               "terminated": terminated}, batch_size=[E, T])
    return data


def values(agent: ResidualAgent, td) -> torch.Tensor:
    return agent.critic_net(*(td[k] for k in OBSERVATION_KEYS))[..., 0]


def reference_gae(agent, data, reward, gamma, lmbda):
    """GAE by its recursion, (E, T): bootstrap unless terminated, cut the trace at every episode end."""
    with torch.no_grad():
        value, next_value = values(agent, data), values(agent, data["next"])
    terminated, done = data["next", "terminated"][..., 0].float(), data["next", "done"][..., 0].float()
    advantage = torch.zeros(E, T)
    for e in range(E):
        last = 0.0
        for t in reversed(range(T)):
            delta = reward[e, t] + gamma * next_value[e, t] * (1 - terminated[e, t]) - value[e, t]
            last = delta + gamma * lmbda * (1 - done[e, t]) * last
            advantage[e, t] = last
    return advantage, advantage + value, value


def reference_losses(agent, flat, args):
    """PPO's clipped losses on the rows ``flat`` (F,), written out: (objective, value loss, entropy term, entropy)."""
    loc, scale = agent.actor_net(*(flat[k] for k in OBSERVATION_KEYS))  # (F, A)
    dist = Normal(loc, scale)
    log_ratio = dist.log_prob(flat[RESIDUAL_KEY]).sum(-1) - flat[LOG_PROB_KEY]  # (F,)
    adv = flat["advantage"][:, 0]
    adv = (adv - adv.mean()) / adv.std()
    eps = args.clip_epsilon
    clipped_ratio = log_ratio.exp().clamp(1 - eps, 1 + eps)
    objective = -torch.minimum(log_ratio.exp() * adv, clipped_ratio * adv).mean()
    value, old, target = values(agent, flat), flat["state_value"][:, 0], flat["value_target"][:, 0]
    critic = F.smooth_l1_loss(value, target, reduction="none")
    if args.clip_value:  # the larger of the losses of the value and of the value clipped around the old one
        critic = torch.maximum(critic, F.smooth_l1_loss(old + (value - old).clamp(-eps, eps), target, reduction="none"))
    critic = args.critic_coeff * critic.mean()
    entropy = dist.entropy().sum(-1).mean()
    return objective, critic, -args.entropy_coeff * entropy, entropy


def reference_diagnostics(agent, flat, args) -> tuple[float, float]:
    """The logged clip fraction (ratios outside 1 +- eps) and approximate KL, mean(log pi_old - log pi)."""
    loc, scale = agent.actor_net(*(flat[k] for k in OBSERVATION_KEYS))
    log_ratio = Normal(loc, scale).log_prob(flat[RESIDUAL_KEY]).sum(-1) - flat[LOG_PROB_KEY]
    outside = (log_ratio.exp() < 1 - args.clip_epsilon) | (log_ratio.exp() > 1 + args.clip_epsilon)
    return float(outside.float().mean()), float(-log_ratio.mean())


@pytest.mark.parametrize("first, normalize_reward, entropy_coeff", [(True, True, 0.03), (False, True, 0.03),
                                                                      (True, False, 0.03), (False, False, 0.0)])
def test_one_update_is_the_clipped_ppo_step_computed_directly(first, normalize_reward, entropy_coeff):
    """One minibatch of the whole batch: the advantages and targets are GAE's on the (scaled) rewards, the logged
    losses and diagnostics are PPO's clipped ones, and the step is Adam's along their sum's gradient clipped to
    max_grad_norm (no entropy term, nor its log, with a zero weight). The first batch enters the input statistics
    before its update, a later one after."""
    args = make_args(normalize_reward=normalize_reward, entropy_coeff=entropy_coeff)
    agent = make_agent()
    if not first:  # statistics from an earlier batch
        agent.update_statistics(make_batch(agent).select("vt_feature", "proprio") * 0.5)
    data = make_batch(agent, first)
    reference, before = copy.deepcopy(agent), copy.deepcopy(data)
    learner = rl.Learner(agent, args, torch.device("cpu"))
    sums = learner.update(data, first=first)

    if first:
        reference.update_statistics(before)
    reward = before["next", "reward"]
    if normalize_reward:
        reward = ReturnScaler(args.gamma, E)(reward, before["next", "done"])
    torch.testing.assert_close(data["next", "reward"], reward, rtol=0, atol=0)
    advantage, target, value = reference_gae(reference, before, reward[..., 0], args.gamma, args.gae_lambda)
    torch.testing.assert_close(data["advantage"][..., 0], advantage)
    torch.testing.assert_close(data["value_target"][..., 0], target)
    torch.testing.assert_close(data["state_value"][..., 0], value)

    flat = data.select(*rl.LOSS_KEYS).reshape(-1)
    objective, critic, entropy_term, entropy = reference_losses(reference, flat, args)
    assert sums["loss_objective"] == pytest.approx(float(objective.detach()), rel=1e-5)
    assert sums["loss_critic"] == pytest.approx(float(critic.detach()), rel=1e-5)
    if entropy_coeff:
        assert sums["entropy"] == pytest.approx(float(entropy.detach()), rel=1e-5)
    else:
        assert "entropy" not in sums and entropy_term == 0
    clip_fraction, kl = reference_diagnostics(reference, flat, args)
    assert sums["clip_fraction"] == pytest.approx(clip_fraction) and 0 < clip_fraction < 1  # some clipped, not all
    assert sums["kl_approx"] == pytest.approx(kl, rel=1e-5, abs=1e-7)
    params = list(reference.parameters())
    grads = torch.autograd.grad(objective + critic + entropy_term, params, allow_unused=True)
    grads = [torch.zeros_like(p) if g is None else g for p, g in zip(params, grads, strict=True)]
    norm = float(torch.linalg.vector_norm(torch.stack([g.norm() for g in grads])))
    assert sums["grad_norm"] == pytest.approx(norm, rel=1e-5) and norm > 2 * args.max_grad_norm  # clipping acts
    step = torch.optim.Adam(params, lr=args.lr)
    for p, g in zip(params, grads, strict=True):
        p.grad = g * (args.max_grad_norm / (norm + 1e-6))
    step.step()
    for (name, p), q in zip(agent.named_parameters(), params, strict=True):
        torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6, msg=name)
    # The input statistics hold the batch after the update either way.
    stats = copy.deepcopy(reference.actor_net.inputs)
    if not first:
        stats.update(before["vt_feature"], before["proprio"])
    assert torch.equal(agent.actor_net.inputs.mean, stats.mean) and torch.equal(agent.actor_net.inputs.var, stats.var)


@pytest.mark.parametrize("clip_value, steps, minibatch", [(True, T, 4), (False, T, 4), (True, 600, 600)])
def test_epochs_pass_over_every_row_in_minibatches_and_log_the_means(monkeypatch, clip_value, steps, minibatch):
    """epochs x (frames_per_batch / minibatch_size) steps; each epoch's minibatches hold every row once (a batch of
    1200 frames too); each step's losses are the clipped ones of its minibatch under the weights of that step (the
    value loss clipped around the values GAE saw once the critic has moved, unless ``clip_value`` is off); the
    logged values are the means of the steps'."""
    args = make_args(epochs=3, minibatch_size=minibatch, max_grad_norm=10.0, lr=0.05, clip_value=clip_value,
                     frames=E * steps, frames_per_batch=E * steps)
    n = 3 * (E * steps // minibatch)  # steps of the update
    per_epoch = n // 3
    agent = make_agent()
    learner = rl.Learner(agent, args, torch.device("cpu"))
    seen, norms, value_clipped = [], [], []
    loss = learner.loss

    def recording(batch):
        out = loss(batch)
        objective, critic, entropy_term, entropy = reference_losses(agent, batch, args)
        assert float(out["loss_objective"]) == pytest.approx(float(objective.detach()), rel=1e-5, abs=1e-7)
        assert float(out["loss_critic"]) == pytest.approx(float(critic.detach()), rel=1e-5, abs=1e-7)
        assert float(out["loss_entropy"]) == pytest.approx(float(entropy_term.detach()), rel=1e-5)
        value = values(agent, batch).detach()
        value_clipped.append(bool(((value - batch["state_value"][:, 0]).abs() > args.clip_epsilon).any()))
        seen.append((batch[RESIDUAL_KEY][:, 0].tolist(), {k: float(out[k].detach()) for k in
                                                           ("loss_objective", "loss_critic", "entropy")}))
        return out

    clip = torch.nn.utils.clip_grad_norm_
    monkeypatch.setattr(torch.nn.utils, "clip_grad_norm_", lambda *a, **k: norms.append(float(clip(*a, **k))) or
                        torch.tensor(norms[-1]))
    learner.loss = recording
    data = make_batch(agent, first=True, T=steps)
    sums = learner.update(data, first=True)
    assert len(seen) == len(norms) == n
    every_row = sorted(data[RESIDUAL_KEY][..., 0].reshape(-1).tolist())
    for epoch in range(3):
        rows = [r for rows, _ in seen[per_epoch * epoch: per_epoch * (epoch + 1)] for r in rows]
        assert sorted(rows) == every_row
    for key in ("loss_objective", "loss_critic", "entropy"):
        assert sums[key] == pytest.approx(sum(s[key] for _, s in seen) / n, rel=1e-6)
    assert sums["grad_norm"] == pytest.approx(sum(norms) / n, rel=1e-6)
    assert all(float(s["step"]) == n for s in learner.optimizer.state.values())
    assert any(value_clipped) or steps != T  # the value clip acts (or would) in some step
