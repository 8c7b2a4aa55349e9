"""Mixed precision: one switch (`fp32`, `bf16`, `fp16`) for training and inference.

Autocast keeps the master weights, the optimizer state and the loss in fp32 and runs the matrix
products in the low precision: bf16 on these CPUs' AMX / AVX-512-BF16 units (about 7x the fp32
matrix throughput, docs/RESULTS.md) or on a GPU; fp16 only on CUDA, where it needs the loss
scaler that `grad_scaler` returns.
"""

from __future__ import annotations

import contextlib
from typing import ContextManager

import torch

from .config import PRECISIONS
_DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16, "fp16": torch.float16}


def dtype_of(precision: str) -> torch.dtype:
    """The torch dtype a precision computes in."""
    return _DTYPES[precision]


def check_precision(precision: str, device: torch.device | str) -> None:
    """ValueError for an unknown precision or one the device cannot run."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; choose from {PRECISIONS}")
    if precision == "fp16" and torch.device(device).type != "cuda":
        raise ValueError("precision fp16 needs a CUDA device; use bf16 on the CPU")


def autocast(precision: str, device: torch.device | str) -> ContextManager:
    """The autocast region for `precision` on `device` (a no-op for fp32)."""
    check_precision(precision, device)
    if precision == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(torch.device(device).type, dtype=dtype_of(precision))


def grad_scaler(precision: str, device: torch.device | str) -> torch.amp.GradScaler:
    """Loss scaling for fp16 (its gradients underflow otherwise); disabled for fp32 and bf16."""
    check_precision(precision, device)
    return torch.amp.GradScaler(torch.device(device).type, enabled=precision == "fp16")
