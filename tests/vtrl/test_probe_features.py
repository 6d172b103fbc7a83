"""The probed features (vtrl.probe_features) against independent computations: the VT-MUSE feature of each step
is the encoder's on the window the one window rule gives, the tactile tokens are the policy's, proprio is a
history."""

import numpy as np
import pytest
import torch

import envs
from encoders import Stage2Model, load_encoder, save_model
from vtrl.data.counterfactual import counterfactual_replays, record_sequences
from vtrl.data.samplers import window_rows
from vtrl.probe_features import FeatureConfig, ProbeFeatures

from ..encoders.conftest import tiny_config as tiny_encoder_config
from ..policies.tiny_act import tiny_policy

TASKS = ["LiftBottle", "PullOutKey"]


@pytest.fixture(scope="module")
def steps():
    env = envs.make_env("PullOutKey", image_size=16, tactile_shape=(8, 8))
    replay = next(counterfactual_replays(env, record_sequences(env, [0])[:1], replays=1, seed=0))
    env.close()
    return {k: v[:12] for k, v in replay.steps.items()}  # the first 12 steps


def test_every_feature_against_an_independent_computation(tmp_path, steps):
    cfg = tiny_encoder_config()
    torch.manual_seed(0)
    encoder_dir = save_model(tmp_path / "encoder", Stage2Model(cfg), cfg, stage=2, tasks=TASKS)
    policy = tiny_policy("act-visuotactile").eval()
    policy.save_pretrained(tmp_path / "policy")
    config = FeatureConfig(camera_size=4, tactile_pool=2, proprio_history=3, extras=("tactile_depth", "tactile_shear"))
    features = ProbeFeatures(config, "PullOutKey", encoder_dir, tmp_path / "policy")
    assert features.names == ["camera", "proprio", "tactile", "tactile_depth", "tactile_shear", "vt_muse",
                              "act_tactile_tokens"]
    shorter = {k: v[:7] for k, v in steps.items()}  # a batch of two replays, one shorter: padded, then cut
    out, short = features([steps, shorter])
    T = len(steps["rgb"])
    assert all(torch.equal(short[k], out[k][:7]) for k in out if k != "vt_muse")
    torch.testing.assert_close(short["vt_muse"], out["vt_muse"][:7], rtol=1e-5, atol=1e-6)  # batch 2 as batch 2
    assert {k: tuple(v.shape) for k, v in out.items()} == {
        "camera": (T, 3 * 4 * 4), "proprio": (T, 3 * 22), "tactile": (T, 2 * 3 * 4 * 4), "tactile_depth": (T, 2 * 16),
        "tactile_shear": (T, 2 * 2 * 16), "vt_muse": (T, cfg.latent_dim), "act_tactile_tokens": out["act_tactile_tokens"].shape}

    # proprio: steps t-2, t-1, t, the first repeated before the start
    for t in (0, 1, 5):
        expected = np.concatenate([steps["proprio"][max(0, t - i)] for i in (2, 1, 0)])
        np.testing.assert_array_equal(out["proprio"][t].numpy(), expected)
    # camera: 4 x 4 blocks of the 16-pixel image, averaged
    block = steps["rgb"][3].reshape(4, 4, 4, 4, 3).mean((1, 3)) / 255.0  # (4, 4, 3)
    np.testing.assert_allclose(out["camera"][3].numpy(), block.transpose(2, 0, 1).ravel(), rtol=1e-6)

    # VT-MUSE: the encoder on the window of each step (window_rows, clamped to the first step), task PullOutKey
    encoder = load_encoder(encoder_dir)
    for t in (0, 3, T - 1):
        rows = window_rows(torch.tensor([t]), torch.tensor([0]), cfg.window_length, cfg.stride)[0]  # (L,)
        window = {k: torch.as_tensor(steps[k][rows.numpy()])[None] for k in ("rgb", "tactile_left", "tactile_right")}
        window["task_id"] = torch.tensor([TASKS.index("PullOutKey")])
        torch.testing.assert_close(out["vt_muse"][t], encoder.encode(window)[0], rtol=1e-5, atol=1e-6)
    # the tactile tokens: the policy's, of one observation at a time
    for t in (0, T - 1):
        obs = {k: steps[k][t] for k in policy.config.observation_keys}
        tokens = policy.tactile_tokens({k: v[None] for k, v in obs.items()})  # (1, N, D)
        torch.testing.assert_close(out["act_tactile_tokens"][t], tokens.flatten(), rtol=1e-5, atol=1e-6)
        assert tokens.shape[-1] == policy.config.d_model


def test_a_policy_that_reads_no_touch_is_refused(tmp_path):
    tiny_policy("act-vision").save_pretrained(tmp_path / "policy")
    with pytest.raises(ValueError, match="expected an act-visuotactile policy"):
        ProbeFeatures(FeatureConfig(), "LiftBottle", policy=tmp_path / "policy")
