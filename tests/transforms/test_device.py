"""VTMuseTransform's device path on the CPU: ``device``, bf16 autocast (the encoder really runs in bfloat16, the
history and the features stay float32, close to float32's) and ``compile``."""

import pytest
import torch
from torchrl.envs import SerialEnv, TransformedEnv

from tests.transforms.tiny import make_env  # first: imports vtrl (MUJOCO_GL) before torchrl
from vtrl.transforms import VTMuseTransform, vt_muse


def rollout(encoder, **kwargs):
    """A seeded 6-step rollout of 2 envs with the transform, and the dtypes the visual ViT returned."""
    dtypes = []
    hook = encoder.visual.register_forward_hook(lambda module, args, out: dtypes.append(out.dtype))
    transform = VTMuseTransform(encoder, **kwargs)
    env = TransformedEnv(SerialEnv(2, make_env), transform)
    env.set_seed(0)
    try:
        td = env.rollout(6, break_when_any_done=False)
    finally:
        env.close()
        hook.remove()
        torch.set_num_threads(1)  # the batched env gives its workers' threads back at close()
    return td, transform, set(dtypes)


def test_bf16_runs_the_encoder_in_bf16_and_writes_float32_features_close_to_float32s(encoder):
    reference, _, ref_dtypes = rollout(encoder)
    td, transform, dtypes = rollout(encoder, amp="bf16", device="cpu")
    assert ref_dtypes == {torch.float32} and dtypes == {torch.bfloat16}  # autocast reached the ViTs
    assert transform.visual_history.dtype == transform.tactile_history.dtype == torch.float32
    for key in ("vt_feature", ("next", "vt_feature")):
        assert td[key].dtype == torch.float32 and td[key].device == torch.device("cpu")
        assert not torch.equal(td[key], reference[key])  # another precision, not float32 again
        torch.testing.assert_close(td[key], reference[key], atol=0.1, rtol=0.1)
    assert transform.amp == "bf16" and transform.task_id.device == torch.device("cpu")


def test_compile_compiles_the_frame_vits_and_only_them(encoder, monkeypatch):
    """``compile=True`` hands the frame ViTs to ``compile_modules`` (tested in tests/vtrl/test_device.py)."""
    calls = []
    monkeypatch.setattr(vt_muse, "compile_modules", lambda enabled, *modules: calls.append((enabled, modules)))
    VTMuseTransform(encoder)
    VTMuseTransform(encoder, compile=True)
    assert calls == [(True, (encoder.visual, encoder.tactile))]  # once: the first transform compiles nothing


def test_a_bad_amp_is_refused_at_construction(encoder):
    with pytest.raises(ValueError, match=r"--amp: expected one of \('none', 'bf16'\), found 'fp8'"):
        VTMuseTransform(encoder, amp="fp8")
