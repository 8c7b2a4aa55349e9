"""The navigator hands freed heap back between runs (nodes/heap.py): the soak's RSS steps came from there."""

from __future__ import annotations

import platform
from pathlib import Path

import pytest

from crossmap_ros.nodes.heap import release_freed_memory


def _rss_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="malloc_trim is glibc's")
def test_freed_fragmented_heap_goes_back_to_the_os() -> None:
    """~200 MB of 4 KB blocks freed around every 50th kept one: glibc keeps the pages (the heap's top
    is pinned) until malloc_trim returns them."""
    blocks = [bytearray(4096) for _ in range(50_000)]
    kept = blocks[::50]
    del blocks
    before = _rss_mib()
    assert release_freed_memory() is True
    assert _rss_mib() < before - 100, "the freed pages were not returned"
    assert len(kept) == 1000
