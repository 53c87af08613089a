"""Per-run credentials for the zenoh bus: only the run's own sessions can join it.

zenoh's user/password authentication (`transport.auth.usrpwd`) is checked when two sessions
open a link: each presents a user and password, and the listening side looks them up in
its dictionary file (lines `user:password`). Every session of a run (the leader's, every
vehicle's, `swarmctl policy`) gets the same pair and the same dictionary, so any two of
them link, and a process without the pair links to none of them: it can neither read the
run's keys nor publish on them (tested both ways in tests/test_bus_auth.py). The pair is
drawn at random for each run and written, readable by its owner alone, to
`<out>/bus.credentials`, which is also the dictionary.
"""

from __future__ import annotations

import os
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vehicles_sim.bus.private_file import read_private_file

CREDENTIALS_FILE = "bus.credentials"


@dataclass(frozen=True)
class BusCredentials:
    user: str
    password: str
    path: Path
    """The file that holds them: one `user:password` line, zenoh's dictionary too."""

    @classmethod
    def generate(cls, directory: Path) -> BusCredentials:
        """A fresh random pair in `directory/bus.credentials`, mode 0600 from its creation."""
        user, password = f"run-{secrets.token_hex(4)}", secrets.token_urlsafe(24)
        path = Path(directory) / CREDENTIALS_FILE
        path.unlink(missing_ok=True)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as fh:
            fh.write(f"{user}:{password}\n")
        return cls(user, password, path)

    @classmethod
    def load(cls, path: Path) -> BusCredentials:
        """The pair in `path`; ValueError unless it is a private file of one such line."""
        text = read_private_file(path, "bus credentials file").decode("utf-8", "replace")
        lines = text.splitlines()
        user, sep, password = lines[0].partition(":") if len(lines) == 1 else ("", "", "")
        if not (sep and user and password):
            raise ValueError(f"bus credentials file {path} must hold one user:password line")
        return cls(user, password, Path(path))

    def usrpwd(self) -> dict[str, Any]:
        """The `transport.auth.usrpwd` block of a session's configuration."""
        return {"user": self.user, "password": self.password,
                "dictionary_file": str(self.path.resolve())}
