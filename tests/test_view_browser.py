"""The live view in a real browser: headless Debian Chromium driven by Playwright follows a
`swarmctl run --processes --view`, sees the vehicles move, the DNN rows fill in with the
report's numbers and a SIGKILLed follower marked lost, and saves a screenshot."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from tests.conftest import free_tcp_port

pytestmark = pytest.mark.slow

CHROMIUM = shutil.which("chromium")
OFFLINE_FLAGS = [
    "--disable-background-networking", "--no-first-run", "--disable-component-update",
    "--disable-sync", "--metrics-recording-only", "--disable-default-apps",
    "--no-default-browser-check", "--disable-domain-reliability", "--no-pings",
    "--disable-features=MediaRouter,OptimizationHints,Translate",
]
"""Keep Chromium off the network: no updates, sync, metrics, or first-run fetches."""
NAME = 'view <img src=x onerror="document.title=1"> & co'
"""A mission name that is markup: the page must show it as text."""
MISSION = f"""\
name: '{NAME}'
origin: {{lat: 47.397742, lon: 8.545594}}
altitude_m: 20
speed_mps: 20
swarm: {{vehicles: 3, formation: line, spacing_m: 10}}
planner: {{processing_rate_gb_per_min: 60, seed: 1}}
bus: {{tasks_per_target: 2}}
targets:
  - {{id: A, east_m: 800.0, north_m: 0.0, task_gb: 4.0}}
  - {{id: B, east_m: 800.0, north_m: 800.0, task_gb: 4.0}}
  - {{id: C, east_m: 0.0, north_m: 800.0, task_gb: 4.0}}
"""
SPEEDUP = "10"
"""About 18 s of wall flight: long enough to kill a follower after a task and see it lost."""
READY_S = 150
"""The vehicle processes' start on a loaded 2-core machine, and the planner's."""
VICTIM = 2
"""The follower killed: vehicle index 2, MAVLink sysid 3."""


def _children() -> dict[int, list[int]]:
    """ppid -> pids, from /proc."""
    tree: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        try:
            stat = (entry / "stat").read_text() if entry.name.isdigit() else ""
        except OSError:
            continue
        if stat:
            tree.setdefault(int(stat.rsplit(")", 1)[1].split()[1]), []).append(int(entry.name))
    return tree


def _is_vehicle(pid: int, index: int) -> bool:
    """Vehicle `index`'s process: forked by the fork server (named `vehicle I`), or started
    as `python -m vehicles_sim.node --index I`."""
    try:
        comm = Path(f"/proc/{pid}/comm").read_text().strip()
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return False
    started = (b"vehicles_sim.node" in argv and b"--index" in argv
               and argv[argv.index(b"--index") + 1] == str(index).encode())
    return comm == f"vehicle {index}" or started


def _vehicle_pid(root: int, index: int) -> int | None:
    """Vehicle `index`'s process among `root`'s descendants."""
    tree, todo = _children(), [root]
    while todo:
        pid = todo.pop()
        if pid != root and _is_vehicle(pid, index):
            return pid
        todo += tree.get(pid, [])
    return None


def _view_url(proc: subprocess.Popen[str], lines: list[str]) -> str:
    """The URL `swarmctl run` prints once the view listens (after the vehicles are up); the
    rest of its output goes on into `lines`."""
    found = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("view: "):
                found.set()

    threading.Thread(target=read, daemon=True).start()
    assert found.wait(READY_S), "".join(lines)[-3000:]
    return next(line for line in lines if line.startswith("view: ")).split()[1]


def _ms(text: str) -> float | None:
    return None if text == "-" else float(text)


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed: `make "
                    "test` installs it with apt-get when run as root on Debian")
def test_browser_follows_a_run_and_marks_a_killed_follower_lost(tmp_path: Path) -> None:
    from playwright.sync_api import expect, sync_playwright

    mission = tmp_path / "view.yaml"
    mission.write_text(MISSION)
    out, port = tmp_path / "out", free_tcp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarmctl", "run", str(mission), "--processes", "--speedup",
         SPEEDUP, "--out", str(out), "--view", str(port)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "COLUMNS": "200"})
    lines: list[str] = []
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                         args=OFFLINE_FLAGS)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            errors: list[str] = []
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            url = _view_url(proc, lines)
            page.goto(url)
            expect(page.locator("#state")).to_have_text("flying", timeout=60_000)
            leader = page.locator('#fleet path.uav[data-sysid="1"]')
            first = leader.get_attribute("transform")
            expect(leader).not_to_have_attribute("transform", first or "", timeout=10_000)
            done = page.locator("#tasks tbody tr td.status", has_text="completed")
            expect(done.first).to_be_visible(timeout=60_000)

            victim = page.locator(f'#vehicles tr[data-sysid="{VICTIM + 1}"]')
            expect(victim.locator("td.status")).to_have_text("flying")
            pid = _vehicle_pid(proc.pid, VICTIM)
            assert pid is not None
            os.kill(pid, signal.SIGKILL)
            expect(victim.locator("td.bus")).to_have_text("down", timeout=10_000)
            expect(victim.locator("td.status")).to_contain_text("lost", timeout=20_000)
            expect(victim).to_have_class("lost")
            expect(page.locator("#state")).to_have_text("ended", timeout=90_000)
            page.screenshot(path=str(tmp_path / "view.png"))

            assert page.locator("#mission").text_content() == NAME
            assert page.locator("#mission *").count() == 0 and page.locator("img").count() == 0
            assert page.title() == f"{NAME}: swarmctl view"
            rows = page.locator("#tasks tbody tr")
            shown = {rows.nth(i).get_attribute("data-task"): {
                c: rows.nth(i).locator(f"td.{c}").text_content() for c in
                ("policy", "status", "aoi", "wall", "reassigned")} for i in range(rows.count())}
            assert errors == []
            browser.close()
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, "".join(lines)[-3000:]  # a vehicle was lost: mission_failed
    report = json.loads((out / "report.json").read_text())
    assert report["vehicles"][str(VICTIM + 1)]["status"] == "lost"
    dnn = report["dnn"]
    assert dnn["tasks"] == len(shown) == 6 and dnn["lost"] == 0
    assert dnn["vehicle_events"][0]["vehicle"] == VICTIM
    for row in dnn["per_task"]:
        cells = shown[row["task"]]
        assert cells["policy"] == f"v{row['policy_version']}"
        assert cells["status"] == row["status"] and cells["reassigned"] == str(row["reassigned"])
        assert _ms(cells["aoi"]) == pytest.approx(row["aoi_model_s"] * 1000, abs=0.051)
        assert _ms(cells["wall"]) == pytest.approx(row["latency_wall_s"] * 1000, abs=0.051)
    assert (tmp_path / "view.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
