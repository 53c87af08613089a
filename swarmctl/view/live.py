"""`swarmctl run`: the flight being flown, as the snapshot source of `--view` and live.json."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from swarmctl.flight.controller import FlightRecord
from swarmctl.view.server import PERIOD_S, ViewServer, parse_address
from swarmctl.view.snapshot import RunState, snapshot

if TYPE_CHECKING:
    from swarmctl.dnn.stage import DnnStage


class LiveSource:
    """The controller's record once it exists, the DNN stage's task records, wall clock now.

    Reads the same objects the terminal table reads, on the same loop, so nothing is copied
    and the flight is never waited for."""

    def __init__(self, stage: DnnStage | None = None):
        self.stage = stage
        """The run's `DnnStage`, or None without a DNN stage."""
        self.record: FlightRecord | None = None
        self.ended = False
        self._last: tuple[float, bool, dict[str, Any]] | None = None
        """(when, ended, snapshot) of the last one built."""

    def __call__(self) -> dict[str, Any] | None:
        """A new snapshot: what the view's server publishes."""
        if self.record is None:
            return None
        stage = self.stage
        now = time.monotonic()
        doc = snapshot(RunState.of(self.record), None if stage is None else stage.summary(),
                       now, self.ended, None if stage is None else stage.slot.version)
        self._last = (now, self.ended, doc)
        return doc

    def recent(self, max_age_s: float = PERIOD_S) -> dict[str, Any] | None:
        """The last snapshot if it was built within `max_age_s` and knows whether the run
        has ended, else a new one. live.json reads this: while a page is open the server
        builds one every period anyway, and the file takes it instead of building its own."""
        last = self._last
        if last is not None and last[1] == self.ended and time.monotonic() - last[0] <= max_age_s:
            return last[2]
        return self()


async def open_live_view(address: str, source: LiveSource) -> ViewServer:
    """Listen on `address` ([HOST:]PORT, loopback unless a host is named) before the flight,
    so a taken port fails the run before anything flies. Mark `source` ended before closing
    it, and the pages keep the last snapshot, marked ended."""
    host, port = parse_address(address)
    return await ViewServer(source, host, port).start()
