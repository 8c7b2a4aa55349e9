"""What this machine's processor can do, read once: the facts that decide the compute precision.

bf16 is fast only on CPUs with bf16 units (Intel AMX-BF16 or AVX512-BF16); elsewhere (AMD Zen 3,
most laptops and robot computers, Intel Ice Lake) PyTorch emulates it and training ran 2-7x slower
than fp32 (docs/RESULTS.md). The flags come from /proc/cpuinfo and, where that cannot be read
(macOS, containers hiding it), from torch's own capability query.
"""

from __future__ import annotations

import functools
import os
import platform
import time
from pathlib import Path
from typing import Any

BF16_FLAGS = ("amx_bf16", "avx512_bf16")
"""CPU flags of hardware bf16 matrix units; one is enough for bf16 to beat fp32."""
DECIDING_FLAGS = ("avx2", "avx512f", "avx512_bf16", "amx_bf16")
"""The flags a speed figure depends on (printed beside it)."""
_TORCH_NAMES = {"avx512f": "avx512_f"}  # torch's capability dict spells some flags differently


def parse_cpuinfo(text: str) -> tuple[str, frozenset[str]]:
    """(model name, flags) of the first processor in a /proc/cpuinfo text."""
    name, flags = "", frozenset()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and not name:
            name = value.strip()
        elif key == "flags" and not flags:
            flags = frozenset(value.split())
        if name and flags:
            break
    return name, flags


@functools.lru_cache(maxsize=1)
def cpu_model_and_flags() -> tuple[str, frozenset[str]]:
    """This machine's CPU model name and flags (empty flags when nothing could be read)."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        name, flags = parse_cpuinfo(cpuinfo.read_text(errors="replace"))
        if flags:
            return name or platform.processor(), flags
    return platform.processor() or platform.machine(), _torch_flags()


def _torch_flags() -> frozenset[str]:
    capability = torch_cpu_capability()
    return frozenset(flag for flag in DECIDING_FLAGS if capability.get(_TORCH_NAMES.get(flag, flag)))


def torch_cpu_capability() -> dict[str, Any]:
    """torch's CPU capability query (an empty dict where this torch has none)."""
    import torch

    query = getattr(getattr(torch._C, "_cpu", None), "_get_cpu_capability", None)
    return dict(query()) if query is not None else {}


def bf16_units(flags: frozenset[str] | None = None) -> list[str]:
    """The bf16 unit flags present (this machine's when `flags` is None)."""
    flags = cpu_model_and_flags()[1] if flags is None else flags
    return [flag for flag in BF16_FLAGS if flag in flags]


def machine_summary() -> dict[str, Any]:
    """What a speed figure needs beside it: CPU model, deciding flags, torch's view, threads."""
    import torch

    name, flags = cpu_model_and_flags()
    capability = torch_cpu_capability()
    return {
        "cpu": name, "cores": os.cpu_count(), "flags": {flag: flag in flags for flag in DECIDING_FLAGS},
        "torch": torch.__version__, "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "torch_bf16_units": {flag: bool(capability.get(flag)) for flag in BF16_FLAGS},
        "threads": torch.get_num_threads(),
    }


def matmul_gflops(dtype_name: str = "fp32", m: int = 256, k: int = 384, n: int = 384,
                  seconds: float = 0.2) -> float:
    """Measured matrix-product rate (GFLOP/s, this thread count) at shapes like the CMT's."""
    import torch

    dtype = {"fp32": torch.float32, "bf16": torch.bfloat16}[dtype_name]
    a, b = torch.randn(m, k, dtype=dtype), torch.randn(k, n, dtype=dtype)
    a @ b  # warm-up (kernel choice, page faults)
    calls, start = 0, time.process_time()
    while (spent := time.process_time() - start) < seconds or calls < 3:
        a @ b
        calls += 1
    return 2 * m * k * n * calls / max(spent, 1e-9) / 1e9
