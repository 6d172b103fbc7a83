"""The TensorDictModule wrapper that TorchRL collectors call."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from tests.policies.tiny_act import observations, tiny_policy, training_batch


@pytest.mark.parametrize("batch", [None, 3])
def test_wrapper_writes_action(variant, batch):
    policy = tiny_policy(variant).eval()
    module = policy.as_tensordict_module()
    assert isinstance(module, TensorDictModule)
    assert list(module.in_keys) == list(policy.config.observation_keys) and list(module.out_keys) == ["action"]
    obs = observations(policy.config, batch)
    td = TensorDict(obs, batch_size=[] if batch is None else [batch])
    out = module(td)
    assert out["action"].shape == ((7,) if batch is None else (batch, 7))
    assert torch.equal(out["action"], policy.predict_chunk(obs)[..., 0, :])


def test_wrapper_nested_keys_and_reset_flag():
    policy = tiny_policy(n_action_steps=3).eval()
    keys = [("next", k) for k in policy.config.observation_keys]
    module = policy.as_tensordict_module(in_keys=keys, reset_key="is_init")
    first = observations(policy.config, 2, seed=0)
    second = observations(policy.config, 2, seed=1)
    chunk_first, chunk_second = policy.predict_chunk(first), policy.predict_chunk(second)

    def td(obs, is_init):
        return TensorDict({"next": obs, "is_init": torch.full((2, 1), is_init)}, batch_size=[2])

    assert torch.equal(module(td(first, True))["action"], chunk_first[:, 0])
    assert torch.equal(module(td(second, False))["action"], chunk_first[:, 1])  # from the queue
    assert torch.equal(module(td(second, True))["action"], chunk_second[:, 0])  # a new episode: replan


def test_wrapper_rejects_wrong_number_of_keys():
    policy = tiny_policy("act-vision")
    with pytest.raises(ValueError, match="rgb"):
        policy.as_tensordict_module(in_keys=["rgb"])


def test_torchrl_rollout_and_collector():
    import gymnasium as gym
    from torchrl.collectors import Collector
    from torchrl.envs import GymWrapper, InitTracker, TransformedEnv

    import envs  # noqa: F401  (registers the tasks)

    env = TransformedEnv(GymWrapper(gym.make("vtrl/LiftBottle-v1")), InitTracker())
    policy = tiny_policy("act-visuotactile", n_action_steps=3).eval()
    module = policy.as_tensordict_module(reset_key="is_init")
    rollout = env.rollout(4, module)
    assert rollout["action"].shape == (4, 7) and torch.isfinite(rollout["action"]).all()
    collector = Collector(env, module, frames_per_batch=4, total_frames=8)
    try:
        batches = [batch["action"].shape for batch in collector]
    finally:
        collector.shutdown()
    assert batches == [(4, 7), (4, 7)]


def test_training_loss_on_a_tensordict_batch():
    """The data pipeline's ChunkLoader yields TensorDicts; forward takes them as it takes dicts."""
    policy = tiny_policy().eval()
    batch = training_batch(policy.config, batch=3)
    torch.manual_seed(0)
    from_dict = policy(batch)[0]
    torch.manual_seed(0)
    from_td = policy(TensorDict(batch, batch_size=[3]))[0]
    assert torch.equal(from_dict, from_td)
