"""Mixed precision: one switch (`auto`, `fp32`, `bf16`, `fp16`) for training and inference.

Autocast keeps the master weights, the optimizer state and the loss in fp32 and runs the matrix
products in the low precision. That pays only where the hardware has it: bf16 on CPUs with AMX-BF16
or AVX512-BF16 units (2-2.3x the fp32 training throughput measured on such a Xeon), on CUDA what
the GPU supports (fp16 needs the loss scaler that `grad_scaler` returns). On every other CPU bf16
is emulated and training ran 2-7x slower than fp32, so `auto`, the default everywhere, picks by the hardware
(`resolve_precision`), and every run records what it used and why.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any, ContextManager

import torch

from . import hardware
from .config import COMPUTE_PRECISIONS, PRECISIONS

_DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16, "fp16": torch.float16}


@dataclass(frozen=True)
class PrecisionChoice:
    """The precision a run asked for, the one it computes in, and why (for its records)."""

    requested: str
    used: str
    reason: str
    warning: str = ""
    """Non-empty when the choice is legal but a bad idea here (bf16 emulated on this CPU)."""
    cpu: str = ""
    """The CPU model the choice was made on (a resumed run may be on another machine)."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def announce(self, log: Callable[[str], None] | None = None) -> None:
        """Say the choice (and any warning) once, where a run's user reads it (stderr by default)."""
        log = log or (lambda text: print(text, file=sys.stderr, flush=True))
        log(f"precision {self.used} ({self.reason})")
        if self.warning:
            log(f"warning: {self.warning}")


def dtype_of(precision: str) -> torch.dtype:
    """The torch dtype a compute precision runs in."""
    return _DTYPES[precision]


def check_precision(precision: str, device: torch.device | str) -> None:
    """ValueError for an unknown precision or one the device cannot run."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; choose from {PRECISIONS}")
    if precision == "fp16" and torch.device(device).type != "cuda":
        raise ValueError("precision fp16 needs a CUDA device; use bf16 on the CPU")


def resolve_precision(requested: str, device: torch.device | str,
                      cpu_flags: frozenset[str] | None = None) -> PrecisionChoice:
    """What `requested` computes in on `device`. `auto`: bf16 on a CPU with bf16 units, else fp32;
    on CUDA bf16 where the GPU supports it, else fp16; fp32 on any other device. An explicit bf16
    on a CPU without bf16 units runs, with a warning that says how much slower it measured.
    `cpu_flags` replaces this machine's /proc/cpuinfo flags (tests fake both kinds of CPU)."""
    check_precision(requested, device)
    kind = torch.device(device).type
    cpu = hardware.cpu_model_and_flags()[0]
    units = hardware.bf16_units(cpu_flags) if kind == "cpu" else []
    if requested != "auto":
        warning = ""
        if requested == "bf16" and kind == "cpu" and not units:
            warning = _emulated_bf16_warning()
        return PrecisionChoice(requested, requested, f"{requested}: asked for", warning, cpu)
    if kind == "cpu":
        if units:
            return PrecisionChoice("auto", "bf16", f"auto: bf16 units on this CPU ({', '.join(units)}) -> bf16",
                                   cpu=cpu)
        return PrecisionChoice("auto", "fp32", "auto: no bf16 units on this CPU (no amx_bf16, avx512_bf16) -> fp32",
                               cpu=cpu)
    if kind == "cuda":
        gpu = torch.cuda.get_device_name(device)
        if torch.cuda.is_bf16_supported():
            return PrecisionChoice("auto", "bf16", f"auto: {gpu} supports bf16 -> bf16", cpu=cpu)
        return PrecisionChoice("auto", "fp16", f"auto: {gpu} has no bf16 -> fp16", cpu=cpu)
    return PrecisionChoice("auto", "fp32", f"auto: no mixed precision chosen for {kind} devices -> fp32", cpu=cpu)


def _emulated_bf16_warning() -> str:
    fp32, bf16 = hardware.matmul_gflops("fp32", seconds=0.05), hardware.matmul_gflops("bf16", seconds=0.05)
    return (f"bf16 on this CPU ({hardware.cpu_model_and_flags()[0]}) is emulated: it has no amx_bf16 or "
            f"avx512_bf16 units. A 256x384x384 matrix product measured {bf16:.0f} GFLOP/s in bf16 against "
            f"{fp32:.0f} in fp32 ({fp32 / max(bf16, 1e-9):.1f}x slower), and whole training updates ran 2-7x "
            f"slower (docs/RESULTS.md); --precision auto picks fp32 here")


def autocast(precision: str, device: torch.device | str) -> ContextManager:
    """The autocast region for a compute precision on `device` (a no-op for fp32)."""
    if precision not in COMPUTE_PRECISIONS:
        raise ValueError(f"autocast needs a resolved precision {COMPUTE_PRECISIONS}, got {precision!r}")
    check_precision(precision, device)
    if precision == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(torch.device(device).type, dtype=dtype_of(precision))


def grad_scaler(precision: str, device: torch.device | str) -> torch.amp.GradScaler:
    """Loss scaling for fp16 (its gradients underflow otherwise); disabled for fp32 and bf16."""
    check_precision(precision, device)
    return torch.amp.GradScaler(torch.device(device).type, enabled=precision == "fp16")
