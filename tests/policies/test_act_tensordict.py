"""ACT on TensorDicts: the data pipeline's batches are TensorDicts, and the loss takes them as it takes dicts.
(In a TorchRL env ACT acts through ``BaseActionTransform``, per env: tests/rl/test_residual.py.)"""

import torch
from tensordict import TensorDict

from tests.policies.tiny_act import tiny_policy, training_batch


def test_training_loss_on_a_tensordict_batch():
    """The data pipeline's ChunkLoader yields TensorDicts; forward takes them as it takes dicts."""
    policy = tiny_policy().eval()
    batch = training_batch(policy.config, batch=3)
    torch.manual_seed(0)
    from_dict = policy(batch)[0]
    torch.manual_seed(0)
    from_td = policy(TensorDict(batch, batch_size=[3]))[0]
    assert torch.equal(from_dict, from_td)
