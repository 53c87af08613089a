"""The view's server over real loopback HTTP: the data endpoint, the stream, what it refuses."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

import aiohttp
import pytest

from swarmctl.errors import UserError
from swarmctl.view.server import ViewServer, is_loopback, parse_address


@pytest.mark.parametrize(("text", "want"), [
    ("8080", ("127.0.0.1", 8080)), ("0.0.0.0:80", ("0.0.0.0", 80)),
    ("[::1]:9000", ("::1", 9000)), ("localhost:0", ("localhost", 0))])
def test_addresses_default_to_loopback(text: str, want: tuple[str, int]) -> None:
    assert parse_address(text) == want


@pytest.mark.parametrize("text", ["", "host:", "80a", "70000", ":", "a b:80", "x/y:80"])
def test_bad_addresses_are_user_errors(text: str) -> None:
    with pytest.raises(UserError, match="expected \\[HOST:\\]PORT"):
        parse_address(text)


def test_loopback_names() -> None:
    assert [is_loopback(h) for h in ("127.0.0.1", "127.3.0.1", "::1", "localhost",
                                     "0.0.0.0", "10.0.0.1", "example.org")] == [
        True, True, True, True, False, False, False]


async def test_snapshots_are_served_and_pushed_and_nothing_else_is() -> None:
    docs: list[dict[str, Any]] = [{"mission": "<i>m</i>", "n": 0}]
    server = await ViewServer(lambda: docs[-1], period_s=0.02).start()
    base = server.url
    try:
        async with aiohttp.ClientSession() as http:
            async with http.get(base + "snapshot.json") as r:
                assert r.status == 200 and await r.json() == docs[-1]
                assert "default-src 'none'" in r.headers["Content-Security-Policy"]
            async with http.get(base) as r:
                assert r.status == 200 and "text/html" in r.headers["Content-Type"]
                assert "/view.js" in await r.text()
            async with http.get(base + "events") as r:
                assert r.headers["Content-Type"] == "text/event-stream"
                first = await r.content.readline()
                assert json.loads(first.removeprefix(b"data: ")) == {"mission": "<i>m</i>",
                                                                      "n": 0}
                docs.append({"mission": "m", "n": 1})
                await r.content.readline()  # the blank line ending the event
                pushed = await asyncio.wait_for(r.content.readline(), 2.0)
                assert json.loads(pushed.removeprefix(b"data: "))["n"] == 1
            async with http.post(base + "events") as r:
                assert r.status == 405  # read-only: no route takes a body
            async with http.get(base + "snapshot.json",
                                headers={"Host": f"rebound.example:{server.port}"}) as r:
                assert r.status == 421
            async with http.get(base + "../pyproject.toml") as r:
                assert r.status == 404
    finally:
        await server.close()


async def test_a_taken_port_is_a_user_error() -> None:
    server = await ViewServer(lambda: None).start()
    try:
        with pytest.raises(UserError, match="cannot listen"):
            await ViewServer(lambda: None, port=server.port).start()
        async with aiohttp.ClientSession() as http, \
                http.get(server.url + "snapshot.json") as r:
            assert r.status == 503  # before the controller exists
    finally:
        await server.close()


async def test_close_sends_the_last_snapshot_and_ends_the_stream() -> None:
    docs = [{"state": "flying"}]
    server = await ViewServer(lambda: docs[-1], period_s=10.0).start()
    async with aiohttp.ClientSession() as http, http.get(server.url + "events") as r:
        assert json.loads((await r.content.readline()).removeprefix(b"data: ")) == docs[0]
        docs.append({"state": "ended"})
        await server.close()
        rest = await asyncio.wait_for(r.content.read(), 2.0)
    assert json.loads(rest.strip().removeprefix(b"data: ")) == {"state": "ended"}


def test_swarmctl_view_names_its_own_option_for_a_bad_address(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from swarmctl.cli import main

    assert main(["view", str(tmp_path), "--listen", "80a"]) == 2
    assert "--listen '80a': expected [HOST:]PORT" in capsys.readouterr().err
