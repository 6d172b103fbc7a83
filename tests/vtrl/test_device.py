"""The device path (``vtrl.training.device``) on the CPU: "auto" resolution, the autocast context each ``--amp``
selects (bf16 really autocasts, here too), the TF32 flags, in-place compilation, and the recipes' flags."""

import warnings

import pytest
import torch
from torch import nn

from vtrl.training.cli import PPOArgs, TorchArgs, torch_device
from vtrl.training.device import AMP_MODES, DEVICES, autocast, compile_modules, resolve_device, set_tf32


def test_auto_is_cuda_exactly_when_torch_sees_a_gpu(monkeypatch):
    assert DEVICES == ("auto", "cpu", "cuda") and TorchArgs().device == "auto" and PPOArgs(frames=8).device == "auto"
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == torch.device("cpu")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)  # a GPU machine, as far as the choice goes
    assert resolve_device("auto") == torch.device("cuda") and resolve_device("cuda") == torch.device("cuda")
    assert resolve_device("cpu") == torch.device("cpu")


def test_cuda_without_a_gpu_and_unknown_names_are_refused(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(SystemExit, match=r"--device cuda: expected a CUDA device, found none.*--device cpu \(or auto"):
        resolve_device("cuda")
    with pytest.raises(ValueError, match=r"--device: expected one of \('auto', 'cpu', 'cuda'\), found 'gpu'"):
        resolve_device("gpu")
    with pytest.raises(ValueError, match=r"--amp: expected one of \('none', 'bf16'\), found 'fp16'"):
        autocast("cpu", "fp16")


@pytest.mark.parametrize("amp", AMP_MODES)
def test_the_autocast_context_of_each_amp_mode(amp):
    """bf16: matmuls run in bfloat16 inside the context (and only there); none: float32 throughout."""
    linear = nn.Linear(4, 3)
    x = torch.randn(2, 4)
    with autocast(torch.device("cpu"), amp):
        inside = linear(x)
        enabled = torch.is_autocast_enabled("cpu")
    assert enabled == (amp == "bf16") and not torch.is_autocast_enabled("cpu")
    assert inside.dtype == (torch.bfloat16 if amp == "bf16" else torch.float32)
    assert linear(x).dtype == torch.float32
    torch.testing.assert_close(inside.float(), linear(x), atol=3e-2, rtol=3e-2)  # bf16: 8 bits of mantissa


def test_autocast_targets_the_device_type_it_is_given():
    """The CUDA branch is the same call with another device type (built, not entered, on a CPU machine, where
    torch warns that it disables it)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        context = autocast(torch.device("cuda", 0), "bf16")
    assert isinstance(context, torch.autocast)
    assert (context.device, context.fast_dtype) == ("cuda", torch.bfloat16)


@pytest.fixture
def precision():
    """Restores CUDA's TF32 flags after the test (they are process-wide)."""
    saved = torch.backends.cuda.matmul.fp32_precision, torch.backends.cudnn.conv.fp32_precision
    yield
    torch.backends.cuda.matmul.fp32_precision, torch.backends.cudnn.conv.fp32_precision = saved


def test_tf32_sets_the_cuda_flags_and_off_leaves_the_defaults(precision):
    before = torch.backends.cuda.matmul.fp32_precision, torch.backends.cudnn.conv.fp32_precision
    set_tf32(False)
    assert (torch.backends.cuda.matmul.fp32_precision, torch.backends.cudnn.conv.fp32_precision) == before
    torch_device(TorchArgs(device="cpu", tf32=True))  # what every recipe calls first
    assert torch.backends.cuda.matmul.fp32_precision == "tf32" == torch.backends.cudnn.conv.fp32_precision


@pytest.mark.slow
def test_compile_modules_compiles_in_place_only_when_asked_and_computes_what_eager_does():
    """In place (the state_dict keys stay), and on the CPU (inductor, C++) the same outputs and gradients as
    eager. Slow: the first torch.compile imports dynamo and inductor (~15 s on a loaded machine)."""
    torch.manual_seed(0)
    eager = nn.Sequential(nn.Linear(8, 16), nn.GELU(), nn.Linear(16, 4))
    compiled = nn.Sequential(nn.Linear(8, 16), nn.GELU(), nn.Linear(16, 4))
    compiled.load_state_dict(eager.state_dict())
    keys = list(compiled.state_dict())
    compile_modules(False, compiled)
    assert compiled._compiled_call_impl is None
    compile_modules(True, compiled)
    assert compiled._compiled_call_impl is not None
    assert list(compiled.state_dict()) == keys  # no "_orig_mod." prefix: checkpoints read as before
    x = torch.randn(5, 8)
    out_e, out_c = eager(x), compiled(x)
    torch.testing.assert_close(out_c, out_e)
    out_e.square().sum().backward()
    out_c.square().sum().backward()
    torch.testing.assert_close(compiled[0].weight.grad, eager[0].weight.grad)
