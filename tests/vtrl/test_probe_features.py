"""The probed features (vtrl.probe_features) against independent computations: the VT-MUSE feature of each step
is the encoder's on the window the one window rule gives, the tactile tokens are the policy's, proprio is a
history."""

import numpy as np
import pytest
import torch

import envs
from encoders import Stage1Model, Stage2Model, load_encoder, save_model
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
    stage1_cfg = tiny_encoder_config(stage1_only=True)  # the "Stage I only" ablation: feature mean_i s_i
    stage1_dir = save_model(tmp_path / "stage1", Stage1Model(stage1_cfg), stage1_cfg, stage=1, tasks=TASKS)
    policy = tiny_policy("act-visuotactile").eval()
    policy.save_pretrained(tmp_path / "policy")
    config = FeatureConfig(camera_size=4, tactile_pool=2, proprio_history=3, extras=("tactile_depth", "tactile_shear"))
    features = ProbeFeatures(config, "PullOutKey", {"vt_muse": encoder_dir, "vt_muse-stage1-only": stage1_dir},
                             tmp_path / "policy")
    assert features.names == ["camera", "proprio", "tactile", "tactile_depth", "tactile_shear", "vt_muse",
                              "vt_muse-stage1-only", "act_tactile_tokens"]
    shorter = {k: v[:7] for k, v in steps.items()}  # a batch of two replays, one shorter: padded, then cut
    out, short = features([steps, shorter])
    T = len(steps["rgb"])
    encoded = ("vt_muse", "vt_muse-stage1-only")
    assert all(torch.equal(short[k], out[k][:7]) for k in out if k not in encoded)
    for k in encoded:  # batch 2 as batch 2
        torch.testing.assert_close(short[k], out[k][:7], rtol=1e-5, atol=1e-6)
    assert {k: tuple(v.shape) for k, v in out.items()} == {
        "camera": (T, 3 * 4 * 4), "proprio": (T, 3 * 22), "tactile": (T, 2 * 3 * 4 * 4), "tactile_depth": (T, 2 * 16),
        "tactile_shear": (T, 2 * 2 * 16), "vt_muse": (T, cfg.latent_dim), "vt_muse-stage1-only": (T, cfg.token_dim),
        "act_tactile_tokens": out["act_tactile_tokens"].shape}

    # proprio: steps t-2, t-1, t, the first repeated before the start
    for t in (0, 1, 5):
        expected = np.concatenate([steps["proprio"][max(0, t - i)] for i in (2, 1, 0)])
        np.testing.assert_array_equal(out["proprio"][t].numpy(), expected)
    # camera: 4 x 4 blocks of the 16-pixel image, averaged
    block = steps["rgb"][3].reshape(4, 4, 4, 4, 3).mean((1, 3)) / 255.0  # (4, 4, 3)
    np.testing.assert_allclose(out["camera"][3].numpy(), block.transpose(2, 0, 1).ravel(), rtol=1e-6)

    # VT-MUSE: the encoder on the window of each step (window_rows, clamped to the first step), task PullOutKey
    # and each further encoder its own, Stage I's without a task id
    for name, path in (("vt_muse", encoder_dir), ("vt_muse-stage1-only", stage1_dir)):
        encoder = load_encoder(path)
        for t in (0, 3, T - 1):
            rows = window_rows(torch.tensor([t]), torch.tensor([0]), cfg.window_length, cfg.stride)[0]  # (L,)
            window = {k: torch.as_tensor(steps[k][rows.numpy()])[None] for k in ("rgb", "tactile_left", "tactile_right")}
            window["task_id"] = torch.tensor([TASKS.index("PullOutKey")])
            torch.testing.assert_close(out[name][t], encoder.encode(window)[0], rtol=1e-5, atol=1e-6)
    assert not torch.allclose(out["vt_muse"][:, :8], out["vt_muse-stage1-only"][:, :8])  # two encoders, two features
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


@pytest.mark.parametrize("name", ["vt-muse", "camera", "vt_muse-", "vt_muse--x", "vt_muse-a/b"])
def test_an_encoder_feature_named_otherwise_is_refused(name):
    with pytest.raises(ValueError, match=r"expected feature names 'vt_muse' or 'vt_muse-<name>'.*found \['"):
        ProbeFeatures(FeatureConfig(), "LiftBottle", {name: "never/read"})
