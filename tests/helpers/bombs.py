"""Decompression bombs and the memory they would take: crafted payloads, and peak-memory probes.

Allocations made through Python (numpy, numcodecs) show in tracemalloc; those made in C
(HDF5's filters, torch's storages) show only in a process's peak resident memory, so
`saeda_peak_rss` runs the command in a child that reports its own.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")
RLE_BLOCK = 1 << 17  # zstd's largest block


def zstd_frame_without_size(n: int) -> bytes:
    """A valid zstd frame of `n` zero bytes whose header declares no content size: a window
    descriptor (128 KiB) and one 4-byte RLE block per 128 KiB, as a streaming `zstd` writes."""
    frame = bytearray(b"\x28\xb5\x2f\xfd" + bytes([0x00, 7 << 3]))
    blocks = n // RLE_BLOCK
    for i in range(blocks):
        frame += ((RLE_BLOCK << 3) | (1 << 1) | (i == blocks - 1)).to_bytes(3, "little") + b"\x00"
    return bytes(frame)


def traced_peak(call: Callable[[], T]) -> tuple[T, int]:
    """What `call` returns, and the peak bytes Python allocations reached while it ran."""
    tracemalloc.start()
    try:
        return call(), tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


# The CLI in a child that writes its peak resident memory to the file named by argv[1] when it
# exits. VmHWM is that of the process's own address space since exec: a child's ru_maxrss
# also counts the parent it was forked from (Linux carries the old one's peak over exec).
_MEASURED_CLI = """
import atexit, sys
def report(path=sys.argv[1]):
    status = open("/proc/self/status").read()
    open(path, "w").write(status.split("VmHWM:")[1].split()[0])
atexit.register(report)
sys.argv = ["saeda", *sys.argv[2:]]
from saeda_collect.cli.main import main
main()
"""


def saeda_peak_rss(args: list[Any], timeout: float = 300) -> tuple[subprocess.CompletedProcess, int]:
    """Run `saeda ARGS` in a child process: its result and its peak resident memory in bytes."""
    with tempfile.TemporaryDirectory() as folder:
        peak = Path(folder) / "peak_kb"
        result = subprocess.run(
            [sys.executable, "-c", _MEASURED_CLI, str(peak), *map(str, args)], capture_output=True, text=True, timeout=timeout
        )
        return result, int(peak.read_text()) * 1024
