"""Reading a secret from a file the way ssh reads a private key: a regular file, small, and
readable by its owner alone. A FIFO or a device would hang the reader or fill memory; a
secret others can read is no secret."""

from __future__ import annotations

import stat
from pathlib import Path


def read_private_file(path: Path, what: str, max_bytes: int = 4096) -> bytes:
    """The file's bytes; ValueError, naming `what` and the file, for anything else."""
    path = Path(path)
    try:
        info = path.stat()
        if not stat.S_ISREG(info.st_mode):
            raise ValueError(f"{what} {path} is not a regular file")
        if info.st_size > max_bytes:
            raise ValueError(f"{what} {path} is {info.st_size} bytes; it holds at most "
                             f"{max_bytes}")
        if info.st_mode & 0o077:
            raise ValueError(f"{what} {path} is readable by others (mode "
                             f"{stat.S_IMODE(info.st_mode):04o}); chmod 600 it")
        return path.read_bytes()
    except OSError as exc:
        raise ValueError(f"{what} {path}: {exc.strerror}") from None
