"""`swarmctl run`: the flight being flown, as the snapshot source of `--view` and live.json."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from swarmctl.flight.controller import FlightRecord
from swarmctl.view.server import ViewServer, parse_address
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

    def __call__(self) -> dict[str, Any] | None:
        if self.record is None:
            return None
        stage = self.stage
        return snapshot(RunState.of(self.record), None if stage is None else stage.summary(),
                        time.monotonic(), self.ended,
                        None if stage is None else stage.slot.version)


class BrowserView:
    """The served view of one flight; `close` at the end."""

    def __init__(self, server: ViewServer, source: LiveSource):
        self.server, self.source = server, source

    @property
    def url(self) -> str:
        return self.server.url

    async def close(self) -> None:
        """The pages keep the last snapshot, marked ended."""
        self.source.ended = True
        await self.server.close()


async def open_live_view(address: str, source: LiveSource) -> BrowserView:
    """Listen on `address` ([HOST:]PORT, loopback unless a host is named) before the flight,
    so a taken port fails the run before anything flies."""
    host, port = parse_address(address)
    return BrowserView(await ViewServer(source, host, port).start(), source)
