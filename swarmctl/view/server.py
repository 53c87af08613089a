"""The view's HTTP server: one page, its script and style, and snapshots pushed over SSE.

aiohttp runs on the asyncio loop the controller already flies on, so the view needs no
thread and reads the ground's state where it lives. Server-sent events, not a WebSocket:
the browser only listens, so there is no channel a command could come back on (read-only by
construction), and `EventSource` reconnects by itself.

One snapshot is made and encoded per period however many pages listen, and only while one
does; a slow page skips to the newest snapshot instead of queueing, so no page can hold the
loop. Every response forbids anything the page did not get from this server (CSP), and on
loopback only requests naming a loopback host are answered (a DNS-rebinding page cannot
read the run).
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import json
import time
from collections.abc import Awaitable, Callable, Mapping
from importlib import resources
from typing import Any

from aiohttp import web

from swarmctl.errors import UserError
from vehicles_sim.bus.nodes import format_address
from vehicles_sim.bus.nodes import parse_address as parse_host_port

Source = Callable[[], dict[str, Any] | None]
"""The newest snapshot, or None before there is one."""
PERIOD_S = 0.25
LOOP_SHARE_WAIT = 4.0
"""Wait this many times a snapshot's cost before the next (the view's share <= 1/5)."""
DEFAULT_HOST = "127.0.0.1"
STATIC = {"/": ("index.html", "text/html"), "/view.js": ("view.js", "text/javascript"),
          "/view.css": ("view.css", "text/css")}
HEADERS = {
    "Content-Security-Policy": "default-src 'none'; script-src 'self'; style-src 'self'; "
                               "connect-src 'self'; img-src 'self'; base-uri 'none'; "
                               "form-action 'none'; frame-ancestors 'none'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
}
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "[::1]")


def parse_address(text: str, option: str = "--view") -> tuple[str, int]:
    """`[HOST:]PORT` -> (host, port); the host is 127.0.0.1 unless named (`[::1]:8080`).
    `option` names the command-line option a bad address came from."""
    try:
        return parse_host_port(text if ":" in text else f"{DEFAULT_HOST}:{text}", option,
                               allow_port_zero=True)
    except ValueError:
        raise UserError(f"{option} {text!r}: expected [HOST:]PORT, PORT within 0-65535"
                        ) from None


def encode(doc: Mapping[str, Any]) -> bytes:
    """A snapshot as the view serves and stores it: compact, strict JSON (no NaN), which
    every browser's JSON.parse reads."""
    return json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()


def decode(data: bytes | str) -> Any:
    """Strict JSON back: NaN and Infinity, which `encode` never writes, are refused."""
    def refuse(constant: str) -> None:
        raise ValueError(f"{constant} is not JSON")

    return json.loads(data, parse_constant=refuse)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _hostname(host: str) -> str:
    """The Host header less its port: `[::1]:8080` -> `[::1]`, `localhost` -> `localhost`."""
    name, sep, port = host.rpartition(":")
    return name if sep and port.isdigit() and not host.endswith("]") else host


class ViewServer:
    """Serves the view of `source` on `host:port` until `close()`."""

    def __init__(self, source: Source, host: str = DEFAULT_HOST, port: int = 0,
                 period_s: float = PERIOD_S, option: str = "--view"):
        self.source, self.host, self.port, self.period_s = source, host, port, period_s
        self.option = option
        """The command-line option the address came from, for the error if it is taken."""
        self._frame = b""
        self._fresh = asyncio.Event()
        self._listeners = 0
        self._closing = False
        self._runner: web.AppRunner | None = None
        self._ticker: asyncio.Task[None] | None = None

    @property
    def url(self) -> str:
        return f"http://{format_address(self.host, self.port)}/"

    async def start(self) -> ViewServer:
        """Bind (a UserError when the port is taken) and start pushing."""
        app = web.Application(middlewares=[self._guard])
        for path in STATIC:
            app.router.add_get(path, self._static)
        app.router.add_get("/favicon.ico", self._no_icon)
        app.router.add_get("/snapshot.json", self._snapshot)
        app.router.add_get("/events", self._events)
        self._runner = web.AppRunner(app, access_log=None, shutdown_timeout=1.0)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port)
        try:
            await site.start()
        except OSError as exc:
            await self._runner.cleanup()
            raise UserError(f"{self.option} {self.host}:{self.port}: cannot listen "
                            f"({exc.strerror or exc})") from None
        self.port = self._runner.addresses[0][1]  # the one bound, when 0 was asked
        self._ticker = asyncio.get_running_loop().create_task(self._tick())
        return self

    async def close(self) -> None:
        """Push the last snapshot to every page, end their streams, stop listening."""
        self._publish()
        self._closing = True
        self._fresh.set()
        if self._ticker is not None:
            self._ticker.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._ticker
        await asyncio.sleep(0.05)  # let the streams write the last frame and return
        if self._runner is not None:
            await self._runner.cleanup()

    def _publish(self) -> None:
        doc = self.source()
        if doc is not None:
            self._frame = encode(doc)
            self._fresh.set()
            self._fresh = asyncio.Event()

    async def _tick(self) -> None:
        """Publish every period while a page listens, and never more than a fifth of the
        loop's time: a snapshot that took c seconds waits at least 4c for the next."""
        while True:
            cost = 0.0
            if self._listeners:
                t0 = time.perf_counter()
                self._publish()
                cost = time.perf_counter() - t0
            await asyncio.sleep(max(self.period_s, LOOP_SHARE_WAIT * cost))

    @web.middleware
    async def _guard(self, request: web.Request,
                     handler: Callable[[web.Request], Awaitable[web.StreamResponse]]
                     ) -> web.StreamResponse:
        """On loopback, answer only requests for a loopback host; every answer gets HEADERS."""
        if is_loopback(self.host) and _hostname(request.host) not in LOOPBACK_NAMES:
            raise web.HTTPMisdirectedRequest(text="this view answers on loopback names only")
        response = await handler(request)
        response.headers.update(HEADERS)
        return response

    async def _static(self, request: web.Request) -> web.Response:
        name, kind = STATIC[request.path]
        body = resources.files(__package__).joinpath("static", name).read_bytes()
        return web.Response(body=body, content_type=kind, charset="utf-8")

    async def _no_icon(self, request: web.Request) -> web.Response:
        """Browsers ask for one; an empty answer keeps their consoles clean."""
        return web.Response(status=204)

    async def _snapshot(self, request: web.Request) -> web.Response:
        doc = self.source()
        if doc is None:
            raise web.HTTPServiceUnavailable(text="no snapshot yet: the run is starting")
        return web.Response(body=encode(doc), content_type="application/json")

    async def _events(self, request: web.Request) -> web.StreamResponse:
        response = web.StreamResponse(headers={"Content-Type": "text/event-stream", **HEADERS})
        await response.prepare(request)
        self._listeners += 1
        try:
            if not self._frame:
                self._publish()
            sent = b""
            while True:
                fresh = self._fresh
                if self._frame and self._frame is not sent:
                    sent = self._frame
                    await response.write(b"data: " + sent + b"\n\n")
                if self._closing:
                    break
                await fresh.wait()
        except ConnectionResetError:
            pass  # the page went away
        finally:
            self._listeners -= 1
        return response
