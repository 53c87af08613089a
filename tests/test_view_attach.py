"""`swarmctl view DIR --attach`: a run started without `--view` keeps its snapshot in
DIR/live.json, and the view follows it while it flies and keeps its end."""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from swarmctl.view.live_file import LIVE_FILE, LiveFileSource, LiveFileWriter
from tests.conftest import free_tcp_port
from tests.mission_texts import two_vehicles


def test_the_file_source_reads_whole_snapshots_and_keeps_the_last_good_one(
        tmp_path: Path) -> None:
    path = tmp_path / LIVE_FILE
    source = LiveFileSource(path)
    assert source() is None  # the run has not flown yet
    path.write_text(json.dumps({"state": "flying", "t_s": 1.0}))
    assert source() == {"state": "flying", "t_s": 1.0}
    for junk in ('{"state": "flying", "t_s"', "[1, 2]", '{"t_s": 3}', "\xff",
                 '{"state": "flying", "t_s": NaN}'):  # the page's JSON.parse refuses NaN
        path.write_text(junk)
        assert source() == {"state": "flying", "t_s": 1.0}, junk
    path.unlink()
    assert source() == {"state": "flying", "t_s": 1.0}
    path.write_text(json.dumps({"state": "ended", "t_s": 9.5}))
    assert source() == {"state": "ended", "t_s": 9.5}


async def test_the_writer_rewrites_the_file_until_cancelled() -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / LIVE_FILE
        calls: list[int] = []

        def source() -> dict[str, object] | None:
            calls.append(1)
            return None if len(calls) == 1 else {"state": "flying", "t_s": float(len(calls))}

        writer = LiveFileWriter(source, path, period_s=0.02)
        task = asyncio.get_running_loop().create_task(writer.run())
        await asyncio.sleep(0.3)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        assert len(calls) >= 5  # no file for the first (no snapshot yet), then every period
        assert json.loads(path.read_text()) == {"state": "flying", "t_s": float(len(calls))}
        assert [p.name for p in Path(tmp).iterdir()] == [LIVE_FILE]  # no temporary left


def _snapshot(port: int) -> dict[str, Any]:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/snapshot.json", timeout=5) as r:
        return json.load(r)


@pytest.mark.slow
def test_a_view_attached_to_a_flying_run_follows_it_to_its_end(tmp_path: Path) -> None:
    (tmp_path / "m.yaml").write_text(two_vehicles("attached"))
    out = tmp_path / "out"
    run = subprocess.Popen([sys.executable, "-m", "swarmctl", "run", str(tmp_path / "m.yaml"),
                            "--speedup", "10", "--no-dnn", "--out", str(out)],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    view = None
    try:
        deadline = time.monotonic() + 60
        while not (out / LIVE_FILE).exists():
            assert run.poll() is None and time.monotonic() < deadline, "no live.json"
            time.sleep(0.1)
        port = free_tcp_port()
        view = subprocess.Popen([sys.executable, "-m", "swarmctl", "view", str(out), "--attach",
                                 "--listen", str(port)],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
        assert view.stdout is not None
        assert view.stdout.readline().startswith(f"view: http://127.0.0.1:{port}/")
        first = _snapshot(port)
        assert first["mission"] == "attached" and first["state"] in ("waiting", "flying")
        moved = False
        while not moved and run.poll() is None:
            time.sleep(0.5)
            doc = _snapshot(port)
            moved = [(v["east_m"], v["north_m"]) for v in doc["vehicles"]] != [
                (v["east_m"], v["north_m"]) for v in first["vehicles"]]
        assert moved, "the vehicles did not move in the attached view"
        assert run.wait(timeout=90) == 0, run.stdout.read() if run.stdout else ""
        last: dict[str, Any] = {}
        for _ in range(20):  # the view reads the file a few times a second
            last = _snapshot(port)
            if last["state"] == "ended":
                break
            time.sleep(0.2)
        report = json.loads((out / "report.json").read_text())
        assert last["state"] == "ended"
        assert last["progress"]["targets_reached"] == sum(
            t["reached_s"] is not None for t in report["targets"]) == 2
        view.send_signal(signal.SIGINT)
        assert view.wait(timeout=30) == 0
    finally:
        for proc in (run, view):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
