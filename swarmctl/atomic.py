"""Files that appear whole or not at all: written beside their place, then renamed over it,
so a run that fails or is killed while writing leaves the previous file, never half of one."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path


def replace_atomically(path: Path, write: Callable[[Path], object]) -> None:
    """`write` the file at a temporary name in `path`'s directory, then rename it to `path`
    (atomic on one filesystem); on any failure the temporary file goes and `path` stays.
    The temporary name keeps the suffix: matplotlib picks the format from it."""
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
