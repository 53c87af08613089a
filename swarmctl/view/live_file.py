"""OUT/live.json: the flying run's snapshot, rewritten a few times a second, so that
`swarmctl view OUT --attach` can follow a run that was started without `--view`.

A file, not a socket: any run has one, whoever started it, it needs no port chosen in
advance, and a viewer that comes and goes costs the run nothing. The file is replaced whole
(`swarmctl.atomic`), so a reader never sees half of one; the writer gives itself at most a
fifth of the loop, as the view's server does.
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

from swarmctl.atomic import replace_atomically
from swarmctl.view.server import LOOP_SHARE_WAIT, Source, decode, encode

LIVE_FILE = "live.json"
PERIOD_S = 0.5


class LiveFileWriter:
    """Writes `source`'s snapshot to `path` every `PERIOD_S` while `run` runs."""

    def __init__(self, source: Source, path: Path, period_s: float = PERIOD_S):
        self.source, self.path, self.period_s = source, path, period_s

    def write(self) -> float:
        """One snapshot to the file now (none before the source has one); its cost, s."""
        started = time.perf_counter()
        doc = self.source()
        if doc is not None:
            data = encode(doc)
            replace_atomically(self.path, lambda tmp: tmp.write_bytes(data))
        return time.perf_counter() - started

    async def run(self) -> None:
        """Until cancelled; a write that fails (a full disk) is tried again next period,
        since the file is for watching and the flight must not stop for it."""
        while True:
            try:
                cost = self.write()
            except OSError:
                cost = 0.0
            await asyncio.sleep(max(self.period_s, LOOP_SHARE_WAIT * cost))


class LiveFileSource:
    """`swarmctl view --attach`'s snapshot source: the newest whole snapshot in `path`.

    Read again only when the file changed; a file that is missing (the run has not flown
    yet) gives None, and one that cannot be read or parsed keeps the last good snapshot,
    so a stray or foreign file never takes the page down."""

    def __init__(self, path: Path):
        self.path = path
        self.doc: dict[str, Any] | None = None
        self.seen: tuple[int, int] | None = None

    def __call__(self) -> dict[str, Any] | None:
        try:
            stat = self.path.stat()
        except OSError:
            return self.doc
        stamp = (stat.st_mtime_ns, stat.st_size)
        if stamp != self.seen:
            self.seen = stamp
            try:
                doc = decode(self.path.read_bytes())
            except (OSError, ValueError):
                return self.doc
            if isinstance(doc, dict) and isinstance(doc.get("state"), str):
                self.doc = doc
        return self.doc
