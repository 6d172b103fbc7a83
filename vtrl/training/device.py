"""The device path: where torch runs, in which precision, compiled or not. Every recipe goes through it.

    device = resolve_device("auto")              # CUDA when torch sees a GPU, else the CPU
    set_tf32(True)                               # float32 matmuls and convolutions on CUDA in TF32
    with autocast(device, "bf16"):               # forward passes in bfloat16 where torch's autocast casts
        loss = model(batch)
    loss.backward()                              # outside: autocast wraps the forward only
    compile_modules(True, model)                 # torch.compile, in place (state_dict keys unchanged)

The choices are functions, not branches at the call sites, so the CPU tests run the code the GPU runs.

bf16 on the CPU is allowed, not refused: torch's CPU autocast runs the same casts (matmuls, convolutions and
attention in bfloat16, reductions and losses in float32) as on CUDA, which is what lets the tests exercise the
bf16 path here. Its speed depends on the CPU: on this one (AVX-512 BF16, AMX) it halved the encoder's step
(``BENCHMARKS.md``, "Device path"); a CPU without bf16 units may run it slower than float32. TF32 has no CPU counterpart: ``set_tf32`` sets CUDA's backend flags, which the
CPU kernels do not read.
"""

from __future__ import annotations

import contextlib
from typing import get_args

import torch

from vtrl.training.cli import Amp, Device

DEVICES, AMP_MODES = get_args(Device), get_args(Amp)


def resolve_device(name: str) -> torch.device:
    """The ``torch.device`` of a ``--device`` value (``DEVICES``); "cuda" without a GPU is refused (SystemExit)."""
    if name not in DEVICES:
        raise ValueError(f"--device: expected one of {DEVICES}, found {name!r}")
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise SystemExit("--device cuda: expected a CUDA device, found none (torch.cuda.is_available() is False): "
                         "pass --device cpu (or auto) or run on a machine with a GPU")
    return torch.device(name)


def autocast(device: torch.device | str, amp: str) -> contextlib.AbstractContextManager:
    """The context a forward pass runs in on ``device``: ``torch.autocast`` to bfloat16 for ``amp="bf16"``, a
    no-op for "none". Wrap the forward (and the loss), not ``backward()``, which follows the forward's casts."""
    if amp not in AMP_MODES:
        raise ValueError(f"--amp: expected one of {AMP_MODES}, found {amp!r}")
    if amp == "none":
        return contextlib.nullcontext()
    return torch.autocast(torch.device(device).type, dtype=torch.bfloat16)


def set_tf32(enabled: bool) -> None:
    """With ``enabled``, CUDA's float32 matmuls and cuDNN convolutions in TF32 (process-wide); else torch's
    defaults stay (matmuls in float32, convolutions already TF32). No effect on CPU kernels."""
    if enabled:
        torch.backends.cuda.matmul.fp32_precision = "tf32"
        torch.backends.cudnn.conv.fp32_precision = "tf32"


def compile_modules(enabled: bool, *modules: torch.nn.Module) -> None:
    """``torch.compile`` each module's ``forward`` in place (``nn.Module.compile``) when ``enabled``: the modules,
    their parameters and their ``state_dict`` keys stay what they were, so checkpoints are unaffected. The first
    calls compile (seconds to minutes); a new input shape may compile again."""
    if enabled:
        for module in modules:
            module.compile()
