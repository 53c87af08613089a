"""What a process that decides sets up first: freed heap memory kept, and one BLAS thread.

Freed memory: a decision builds numpy temporaries of a few hundred KiB (the look-ahead's stage
table at large N), and whatever the process does between two decisions (a state reset,
telemetry, a bus message) frees and allocates around them. With glibc's defaults such blocks
are mapped and unmapped afresh, or the heap's top is trimmed and regrown, so the next decision
faults its pages in again, which is expensive on virtual machines. Blocks above
`MMAP_THRESHOLD` (a large DNN activation) are still mapped and returned as before; the heap
keeps at most `TRIM_THRESHOLD` free at its top.

One BLAS thread: the set policies' scorer multiplies small float32 matrices in numpy, and
OpenBLAS splits products of that size over every core; beside other work the threads wait for
each other. Issue 14's decision budgets are for one thread. Both effects are measured in
docs/learning.md ("Fifth round").
"""

from __future__ import annotations

import ctypes
import os

from threadpoolctl import threadpool_limits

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


def one_blas_thread() -> None:
    """Limit numpy's BLAS to one thread in this process (torch's own pool is set apart).
    numpy is imported first: threadpoolctl limits only the libraries already loaded."""
    import numpy  # noqa: F401

    threadpool_limits(limits=1, user_api="blas")


def for_decisions() -> None:
    """Both settings, for a process that decides, trains or forks vehicles that do."""
    keep_freed_memory()
    one_blas_thread()
