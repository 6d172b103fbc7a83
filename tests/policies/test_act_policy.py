"""ACTPolicy: shapes, loss and padding, gates, normalisation, action queue, temporal ensembling."""

import math

import pytest
import torch

from tests.policies.tiny_act import CHUNK, dataset_stats, observations, tiny_config, tiny_policy, training_batch
from vtrl.policies import VARIANTS, ACTPolicy
from vtrl.policies.temporal_ensembler import TemporalEnsembler
from envs import PROPRIO_DIM


# --- Shapes ---------------------------------------------------------------------------------------
def test_shapes(variant):
    policy = tiny_policy(variant)
    loss, logs = policy(training_batch(policy.config, batch=3))
    assert loss.shape == () and torch.isfinite(loss)
    assert set(logs) == {"loss", "l1_loss", "kl_loss"}
    assert logs["loss"] == pytest.approx(logs["l1_loss"] + 10.0 * logs["kl_loss"], rel=1e-5)
    loss.backward()
    policy.eval()
    assert policy.predict_chunk(observations(policy.config, 3)).shape == (3, CHUNK, 7)
    assert policy.predict_chunk(observations(policy.config, None)).shape == (CHUNK, 7)
    assert policy.select_action(observations(policy.config, None)).shape == (7,)
    policy.reset()
    assert policy.select_action(observations(policy.config, 3)).shape == (3, 7)


def test_single_observation_equals_batch_row(variant):
    policy = tiny_policy(variant).eval()
    batch = observations(policy.config, 3)
    single = {k: v[1] for k, v in batch.items()}
    torch.testing.assert_close(policy.predict_chunk(single), policy.predict_chunk(batch)[1], rtol=1e-5, atol=1e-5)


def test_eval_is_deterministic_train_is_not():
    policy = tiny_policy()
    obs = observations(policy.config, 2)
    policy.eval()
    assert torch.equal(policy.predict_chunk(obs), policy.predict_chunk(obs))
    policy.train()
    assert not torch.equal(policy.predict_chunk(obs), policy.predict_chunk(obs))  # dropout


def test_variants_read_only_their_inputs(variant):
    policy = tiny_policy(variant).eval()
    obs = observations(policy.config, 2)
    base = policy.predict_chunk(obs)
    for key in ("tactile_left", "vt_feature"):
        changed = dict(obs)
        if key in obs:
            changed[key] = torch.flip(obs[key], dims=[0])  # swap the two samples' values
            assert not torch.allclose(policy.predict_chunk(changed), base), key
    extra = dict(observations(tiny_config("act-vt-muse"), 2), **obs)  # extra keys are ignored
    assert torch.equal(policy.predict_chunk(extra), base)


# --- Loss -----------------------------------------------------------------------------------------
def _loss(policy, batch):
    torch.manual_seed(7)  # the same z sample each time
    return policy(batch)[0].item()


def test_padding_mask_honoured_in_loss():
    policy = tiny_policy(dropout=0.0).train()  # training mode: z is sampled from the posterior, which sees the chunk
    batch = training_batch(policy.config, batch=4, n_pad=2)
    reference = _loss(policy, batch)
    padded_changed = dict(batch, action=batch["action"].clone())
    padded_changed["action"][:, -2:] = 100.0  # garbage past the episode's end
    assert _loss(policy, padded_changed) == reference
    valid_changed = dict(batch, action=batch["action"].clone())
    valid_changed["action"][:, 0] += 0.5
    assert _loss(policy, valid_changed) != reference


def test_l1_is_mean_over_valid_steps():
    policy = tiny_policy(use_vae=False).eval()
    batch = training_batch(policy.config, batch=2, n_pad=3)
    loss, logs = policy(batch)
    predicted = policy.action_normalizer.normalize(policy.predict_chunk(batch))
    target = policy.action_normalizer.normalize(batch["action"])
    expected = (predicted - target)[:, : CHUNK - 3].abs().mean()
    assert logs["kl_loss"] == 0.0
    assert loss.item() == pytest.approx(expected.item(), rel=1e-5)


def test_eval_mode_loss_is_the_acting_policy_s_with_z_zero():
    """In eval() mode the loss is that of the policy that acts (z = 0), whatever the chunk: a
    validation loss; in training mode the posterior's z, which reads the chunk, changes the prediction."""
    policy = tiny_policy(dropout=0.0)
    batch = training_batch(policy.config, batch=3, n_pad=0)
    other = dict(batch, action=-batch["action"])
    target = policy.action_normalizer.normalize(other["action"])
    loss, logs = policy.eval()(other)
    expected = (policy.action_normalizer.normalize(policy.predict_chunk(batch)) - target).abs().mean()
    assert logs["kl_loss"] == 0.0 and loss.item() == pytest.approx(expected.item(), rel=1e-5)
    policy.train()
    torch.manual_seed(0)
    inputs, _ = policy._inputs(batch)
    a = policy.network(inputs, policy.action_normalizer.normalize(batch["action"]), batch["action_is_pad"])[0]
    torch.manual_seed(0)
    b = policy.network(inputs, target, batch["action_is_pad"])[0]
    assert not torch.allclose(a, b)


def test_kl_is_that_of_torch_distributions():
    """The KL term: KL(N(mu, sigma^2) || N(0, I)) of torch.distributions on the posterior the network returns,
    summed over latent dimensions, averaged over the batch; the loss weighs it by kl_weight."""
    policy = tiny_policy(kl_weight=3.0, dropout=0.0).train()  # the posterior is sampled in training mode
    seen = []
    policy.network.register_forward_hook(lambda module, args, out: seen.append(out[1]))
    loss, logs = policy(training_batch(policy.config, batch=3))
    mu, log_sigma_x2 = seen[0]  # (B, latent) each
    posterior = torch.distributions.Normal(mu.double(), (0.5 * log_sigma_x2.double()).exp())
    prior = torch.distributions.Normal(torch.zeros_like(mu.double()), torch.ones_like(mu.double()))
    expected = torch.distributions.kl_divergence(posterior, prior).sum(-1).mean()
    assert mu.shape == (3, policy.config.latent_dim) and expected > 0.01
    assert logs["kl_loss"] == pytest.approx(expected.item(), rel=1e-5)
    assert loss.item() == pytest.approx(logs["l1_loss"] + 3.0 * logs["kl_loss"], rel=1e-5)


def test_training_batch_errors():
    policy = tiny_policy()
    batch = training_batch(policy.config)
    with pytest.raises(KeyError, match="action_is_pad"):
        policy({k: v for k, v in batch.items() if k != "action_is_pad"})
    with pytest.raises(ValueError, match="chunk_size = 5"):
        policy(dict(batch, action=batch["action"][:, :3], action_is_pad=batch["action_is_pad"][:, :3]))


# --- Gated cross-attention -----------------------------------------------------------------------
def test_gate_initial_value():
    policy = tiny_policy("act-vt-muse")
    gates = policy.network.gated_cross_attention
    assert sorted(int(k) for k in gates) == [1, 3]
    for layer in gates.values():
        assert layer.gamma.item() == -3.0
        assert layer.gate.item() == pytest.approx(1 / (1 + math.exp(3.0)))  # 0.0474
        assert layer.gamma.requires_grad
    memory = policy.network.memory_adapter
    assert [type(m).__name__ for m in memory.net] == ["LayerNorm", "Linear", "GELU", "Linear"]
    custom = tiny_policy("act-vt-muse", gate_init=-5.0, cross_attention_after_layers=(2, 3))
    assert sorted(custom.network.gated_cross_attention) == ["2", "3"]
    assert custom.network.gated_cross_attention["2"].gate.item() == pytest.approx(1 / (1 + math.exp(5.0)))


def test_baselines_have_no_memory(variant):
    network = tiny_policy(variant).network
    assert hasattr(network, "gated_cross_attention") == (variant == "act-vt-muse")
    assert hasattr(network, "tactile_backbone") == (variant != "act-vision")


def test_gate_scales_the_memory_read_out():
    """X' = X + g CrossAttn(X, U, U): with g -> 0 the memory has no influence."""
    policy = tiny_policy("act-vt-muse", gate_init=-60.0).eval()
    obs = observations(policy.config, 2)
    other = dict(obs, vt_feature=obs["vt_feature"].flip(0))
    assert torch.allclose(policy.predict_chunk(obs), policy.predict_chunk(other), atol=1e-6)


# --- Normalisation and inputs --------------------------------------------------------------------
def test_missing_stats_raise():
    policy = ACTPolicy(tiny_config())
    with pytest.raises(RuntimeError, match="statistics are not set"):
        policy.predict_chunk(observations(policy.config, 2))


def test_stats_are_buffers_and_std_is_bounded():
    policy = tiny_policy()
    stats = dataset_stats(policy.config)
    stats["proprio"] = {"mean": [0.0] * PROPRIO_DIM, "std": [0.0] * PROPRIO_DIM}
    stats["action"] = {"mean": [0.5] * 7, "std": [2.0] * 7}
    policy.set_normalization(stats)
    state = policy.state_dict()
    assert torch.equal(state["proprio_normalizer.std"], torch.full((PROPRIO_DIM,), 1e-3))
    assert torch.equal(state["action_normalizer.mean"], torch.full((7,), 0.5))
    with pytest.raises(ValueError, match=r"7 entries"):
        policy.set_normalization({**stats, "action": {"mean": [0.0] * 6, "std": [1.0] * 6}})


@pytest.mark.parametrize("variant", VARIANTS)
def test_every_input_is_standardised(variant):
    """Each key the policy reads (and the action) has statistics, and the network sees (x - mean) / std."""
    policy = tiny_policy(variant).eval()
    expected = {"act-vision": ["rgb", "proprio", "action"],
                "act-visuotactile": ["rgb", "tactile_left", "tactile_right", "proprio", "action"],
                "act-vt-muse": ["rgb", "tactile_left", "tactile_right", "proprio", "vt_feature", "action"]}[variant]
    assert list(policy.normalized_keys) == expected
    obs = observations(policy.config, 3)
    inputs, _ = policy._inputs(obs)
    for key in policy.config.observation_keys:
        raw = obs[key].permute(0, 3, 1, 2).float() / 255.0 if obs[key].dtype == torch.uint8 else obs[key]
        n = policy.normalizer(key)
        torch.testing.assert_close(inputs[key], (raw - n.mean) / n.std)
        assert not torch.equal(inputs[key], raw)  # the statistics are not the identity
    with pytest.raises(KeyError, match="vt_feature" if variant == "act-vt-muse" else "rgb"):
        policy.set_normalization({k: v for k, v in dataset_stats(policy.config).items()
                                  if k != ("vt_feature" if variant == "act-vt-muse" else "rgb")})


def test_vt_feature_statistics_reach_the_memory():
    """A near-constant vt_feature (a fixed pattern plus a 0.5 % signal) reaches the memory adapter as a
    unit-scale signal once standardised with its own statistics: the adapter's input differs between
    samples by O(1), not by the pattern's 0.5 %."""
    policy = tiny_policy("act-vt-muse").eval()
    g = torch.Generator().manual_seed(0)
    pattern = torch.randn(policy.config.vt_feature_dim, generator=g)  # (Z,)
    features = pattern + 0.005 * torch.randn(64, policy.config.vt_feature_dim, generator=g)  # (N, Z)
    stats = dataset_stats(policy.config)
    stats["vt_feature"] = {"mean": features.mean(0), "std": features.std(0)}
    policy.set_normalization(stats)
    obs = dict(observations(policy.config, 64), vt_feature=features)
    seen = policy._inputs(obs)[0]["vt_feature"]  # (N, Z)
    assert seen.std(0).mean() > 0.9 and seen.mean(0).abs().max() < 1e-4


def test_actions_are_unnormalised():
    policy = tiny_policy().eval()
    obs = observations(policy.config, 2)
    normalised = policy.network(policy._inputs(obs)[0])[0]
    expected = normalised * policy.action_normalizer.std + policy.action_normalizer.mean
    torch.testing.assert_close(policy.predict_chunk(obs), expected)


def test_bad_observations_raise():
    policy = tiny_policy().eval()
    obs = observations(policy.config, 2)
    with pytest.raises(KeyError, match="vt_feature"):
        policy.predict_chunk({k: v for k, v in obs.items() if k != "vt_feature"})
    with pytest.raises(ValueError, match="uint8"):
        policy.predict_chunk(dict(obs, rgb=obs["rgb"].float()))
    with pytest.raises(ValueError, match="proprio"):
        policy.predict_chunk(dict(obs, proprio=obs["proprio"][:, :10]))


def test_numpy_observations():
    policy = tiny_policy().eval()
    obs = observations(policy.config, None)
    assert torch.equal(policy.predict_chunk({k: v.numpy() for k, v in obs.items()}), policy.predict_chunk(obs))


# --- Action queue ---------------------------------------------------------------------------------
class _CountCalls:
    def __init__(self, module):
        self.n = 0
        module.register_forward_hook(self)

    def __call__(self, *args):
        self.n += 1


def test_action_queue_and_reset():
    policy = tiny_policy(n_action_steps=3).eval()
    calls = _CountCalls(policy.network)
    obs = observations(policy.config, None)
    chunk = policy.predict_chunk(obs)
    calls.n = 0
    taken = [policy.select_action(obs) for _ in range(3)]
    assert calls.n == 1  # one chunk for three steps
    for step in range(3):
        assert torch.equal(taken[step], chunk[step])
    policy.select_action(obs)
    assert calls.n == 2  # queue empty -> a new chunk
    policy.reset()
    assert torch.equal(policy.select_action(obs), chunk[0])  # reset -> replan from the same observation
    assert calls.n == 3


def test_batched_queue_needs_reset_when_batch_changes():
    policy = tiny_policy(n_action_steps=3).eval()
    obs3 = observations(policy.config, 3)
    chunk = policy.predict_chunk(obs3)
    assert torch.equal(policy.select_action(obs3), chunk[:, 0])
    assert torch.equal(policy.select_action(obs3), chunk[:, 1])
    with pytest.raises(ValueError, match="reset"):
        policy.select_action(observations(policy.config, 2))
    policy.reset()
    assert policy.select_action(observations(policy.config, 2)).shape == (2, 7)


# --- Temporal ensembling -------------------------------------------------------------------------
def _ensemble_by_hand(chunks: list[torch.Tensor], coeff: float) -> list[torch.Tensor]:
    """Action at step t = sum_i w_i a_t^(i) / sum_i w_i over the chunks that cover t, oldest first,
    w_i = exp(-coeff * i)."""
    k = chunks[0].shape[1]
    out = []
    for t in range(len(chunks)):
        predictions = [chunks[s][:, t - s] for s in range(max(0, t - k + 1), t + 1)]  # oldest first
        weights = [math.exp(-coeff * i) for i in range(len(predictions))]
        out.append(sum(w * p for w, p in zip(weights, predictions)) / sum(weights))
    return out


@pytest.mark.parametrize("coeff", [0.01, 0.5])
def test_temporal_ensembler_against_hand_computation(coeff):
    torch.manual_seed(0)
    chunks = [torch.randn(2, 4, 7, dtype=torch.float64) for _ in range(11)]
    ensembler = TemporalEnsembler(coeff, chunk_size=4)
    got = [ensembler.update(c) for c in chunks]
    for step, (a, b) in enumerate(zip(got, _ensemble_by_hand(chunks, coeff), strict=True)):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12, msg=f"step {step}")
    ensembler.reset()
    assert torch.equal(ensembler.update(chunks[5]), chunks[5][:, 0])


def test_oldest_prediction_weighted_most():
    ensembler = TemporalEnsembler(0.01, chunk_size=3)
    ensembler.update(torch.zeros(1, 3, 1))  # oldest says 0
    action = ensembler.update(torch.ones(1, 3, 1))  # newest says 1
    w0, w1 = 1.0, math.exp(-0.01)
    assert action.item() == pytest.approx(w1 / (w0 + w1))
    assert action.item() < 0.5


def test_policy_temporal_ensembling():
    policy = tiny_policy(temporal_ensembling=True, n_action_steps=1).eval()
    sequence = [observations(policy.config, 2, seed=s) for s in range(7)]
    chunks = [policy.predict_chunk(obs) for obs in sequence]
    got = [policy.select_action(obs) for obs in sequence]
    for a, b in zip(got, _ensemble_by_hand([c.double() for c in chunks], 0.01), strict=True):
        torch.testing.assert_close(a, b.float(), rtol=1e-6, atol=1e-6)
    policy.reset()
    assert torch.equal(policy.select_action(sequence[3]), chunks[3][:, 0])
