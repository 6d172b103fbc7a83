"""BC's validation loss: the acting policy's masked L1 on held-out chunks, against a direct computation."""

import torch

from vtrl.bc import normalization_stats, validation_l1
from vtrl.data import build_dataset, open_dataset, write_episode
from vtrl.policies import ACTPolicy

from ..data.conftest import make_steps
from ..policies.tiny_act import tiny_config


def test_validation_l1_is_the_acting_policy_s_masked_l1_on_held_out_chunks(tmp_path):
    files = [write_episode(tmp_path / f"e{i}.npz", make_steps(6 + i, seed=i, image=16, tactile=8), "LiftBottle", i)
             for i in range(4)]
    ds = open_dataset(build_dataset(files, tmp_path / "data", ["LiftBottle"], bc_per_task=2, heldout_per_task=2))
    config = tiny_config("act-visuotactile", dropout=0.1)
    rows, held = ds.rows("LiftBottle", "bc"), ds.rows("LiftBottle", "heldout")
    assert len(held) == 8 + 9
    torch.manual_seed(0)
    policy = ACTPolicy(config, normalization_stats(ds, rows, tuple(config.normalized_keys))).train()

    total, steps = 0.0, 0
    for row in held.tolist():  # one chunk at a time, by hand
        end = int(ds.episode_end[row])
        obs = {k: ds.td[k][row] for k in config.observation_keys}
        predicted = policy.action_normalizer.normalize(policy.eval().predict_chunk(obs))  # (K, 7), z = 0
        n = min(config.chunk_size, end - row + 1)  # the chunk's steps inside the episode
        target = policy.action_normalizer.normalize(ds.td["action"][row:row + n])
        total += float((predicted[:n] - target).abs().sum())
        steps += n
    policy.train()
    got = validation_l1(policy, ds, held, batch_size=5)  # batches that cut across episodes
    assert abs(got - total / (steps * 7)) < 1e-5
    assert policy.training  # the mode is restored
    assert validation_l1(policy, ds, held, batch_size=5) == got  # no dropout, no z sample: deterministic
    assert abs(validation_l1(policy, ds, held) - got) < 1e-6  # the batching does not matter
