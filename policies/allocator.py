"""Keep freed heap memory in the process instead of handing it back to the kernel each time.

A decision builds numpy temporaries of 0.1-0.7 MB (the look-ahead's stage table at N = 32 to
64), and whatever the process does between two decisions (a state reset, telemetry, a bus
message) frees and allocates around them. With glibc's defaults such blocks are mapped and
unmapped afresh, or the heap's top is trimmed and regrown, so the next decision pays a page
fault per 4 KiB touched, and a page fault is expensive on the virtual machines this project
runs on. Measured (`swarmctl bench decision --uavs 64`, docs/learning.md, "Fifth round"):
885 faults per state and decision and a 4.0 ms median with the defaults, 2.6 ms with the
thresholds below. Blocks above `MMAP_THRESHOLD` (a large DNN activation) are still mapped
and returned as before; the heap keeps at most `TRIM_THRESHOLD` free at its top.
"""

from __future__ import annotations

import ctypes
import os

M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
"""glibc's `mallopt` parameters (malloc.h)."""
MMAP_THRESHOLD = 4 << 20
TRIM_THRESHOLD = 32 << 20
USER_SETTINGS = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "GLIBC_TUNABLES")
"""Environment variables by which a user tunes glibc's malloc: if any is set, it wins."""


def keep_freed_memory() -> bool:
    """Set the thresholds for this process and the processes it forks; False where the C
    library is not glibc or the user tuned malloc through the environment."""
    if any(name in os.environ for name in USER_SETTINGS):
        return False
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
