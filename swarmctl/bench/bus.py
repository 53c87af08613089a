"""`swarmctl bench bus`: the bus's throughput and latency, between real OS processes."""

from __future__ import annotations

import json
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
from rich.console import Console
from rich.table import Table

from swarmctl.console import make_console
from swarmctl.errors import UserError

if TYPE_CHECKING:
    from swarmctl.bench.bus_fleet import Fleet

CODEC_SIZES = (64 << 10, 1 << 20, 8 << 20)
CODEC_TARGET = 0.15
"""Our codec within 15 % of raw zenoh throughput at 1 MB and 8 MB (issue 7)."""


@dataclass
class Section:
    """One table of the bench: a title, its rows as plain dicts and lines under it."""

    key: str
    """The table's name in `--json`."""
    title: str
    columns: dict[str, str]
    """Row key -> column header, in display order."""
    rows: Sequence[Mapping[str, Any]]
    notes: list[str] = field(default_factory=list)


def _size_label(n: int) -> str:
    return f"{n >> 20} MB" if n >= 1 << 20 else f"{n >> 10} KB"


@dataclass(frozen=True)
class BenchOptions:
    rounds: int
    threads: int
    """torch intra-op threads in every process that runs the model (0: torch's default)."""


def codec_section(opts: BenchOptions) -> list[Section]:
    """TCP socket, raw zenoh bytes and our tensor codec at 64 KB, 1 MB and 8 MB."""
    from swarmctl.bench.bus_codec import LABELS, WINDOW, measure_codec, rows_as_dicts

    rounds = opts.rounds
    rows = rows_as_dicts(measure_codec(list(CODEC_SIZES), rounds=rounds))
    raw = {r["payload_bytes"]: r["throughput_mb_s"] for r in rows
           if r["transport"] == LABELS["raw"]}
    notes = []
    for row in rows:
        row["vs_raw_zenoh"] = row["throughput_mb_s"] / raw[row["payload_bytes"]] - 1
        row["payload"] = _size_label(row["payload_bytes"])
        if row["transport"] == LABELS["codec"] and row["payload_bytes"] >= 1 << 20:
            met = row["vs_raw_zenoh"] >= -CODEC_TARGET
            notes.append(f"codec at {row['payload']}: {row['vs_raw_zenoh']:+.1%} vs zenoh bytes "
                         f"(target within {CODEC_TARGET:.0%}): {'met' if met else 'MISSED'}")
    columns = {"transport": "transport", "payload": "payload", "messages": "msgs",
               "throughput_mb_s": "MB/s", "latency_p50_ms": "RTT p50 ms",
               "vs_raw_zenoh": "vs bytes"}
    notes.insert(0, f"one way, {WINDOW} in flight, median of {rounds} rounds; "
                    "RTT: payload out, 1-byte ack back")
    return [Section("codec", "Tensor codec between two OS processes on loopback", columns,
                    rows, notes)]


SPLIT_COUNTS = (1, 2, 4, 8)
SPLIT_TARGET_PCT = 10.0
"""Bus plus codec overhead under 10 % of the compute time at 640 split four ways (issue 7)."""
HOTSWAP_TARGET_MS = 200.0


@contextmanager
def _fleet(n: int, threads: int = 0) -> Iterator[Fleet]:
    """`n` follower processes with policy agents, keyed with the bench's own key."""
    from swarmctl.bench.bus_fleet import KEY, Fleet

    with tempfile.TemporaryDirectory() as tmp:
        key_file = Path(tmp) / "policy.key"
        key_file.write_bytes(KEY)
        key_file.chmod(0o600)
        fleet = Fleet(n, key_file, threads)
        try:
            yield fleet
        finally:
            fleet.close()


def split_section(opts: BenchOptions) -> list[Section]:
    """One YOLOv5s@640 task over 1, 2, 4, 8 follower processes against it whole here."""
    from swarmctl.bench.bus_fleet import split_rows

    with _fleet(max(SPLIT_COUNTS), opts.threads) as fleet:
        rows, profile = split_rows(fleet, SPLIT_COUNTS, opts.rounds, opts.threads)
    four = next(r for r in rows if r["followers"] == 4)
    met = four["overhead_pct"] < SPLIT_TARGET_PCT
    threads = f"{opts.threads} torch thread(s)" if opts.threads else "torch's default threads"
    notes = [f"median of {opts.rounds} rounds after 2 warm-up rounds; {threads} in every "
             "process; cuts at equal FLOPs shares; compute: Σ stage compute, each stage "
             "timed in its process",
             "overhead = end-to-end - Σ compute (bus, codec, hand-offs), % of Σ compute; "
             "vs whole % = end-to-end vs whole (the old definition)",
             f"4-way overhead {four['overhead_pct']:.1f} % of compute (target under "
             f"{SPLIT_TARGET_PCT:g} %): {'met' if met else 'MISSED'}"]
    columns = {"setup": "setup", "cuts": "cuts", "whole_ms": "whole ms",
               "compute_ms": "Σ compute ms", "latency_ms": "end-to-end ms",
               "overhead_ms": "overhead ms", "overhead_pct": "overhead %",
               "vs_whole_pct": "vs whole %"}
    profile_notes = [
        "hop: sender's compute end (leader: its submit) to the frame's callback = encode, "
        "shm write, put, transfer; copy: that encode + shm write timed in this process",
        "decode: to_bytes + decode; wait: decoded to the worker's start (leader: to its "
        "main thread)"]
    profile_columns = {"stage": "stage", "in_mb": "in MB", "hop_ms": "hop ms",
                       "copy_ms": "copy ms", "decode_ms": "decode ms", "wait_ms": "wait ms",
                       "compute_ms": "compute ms"}
    return [Section("split", "One YOLOv5s@640 task split over follower processes", columns,
                    rows, notes),
            Section("split_profile", "Where the 4-way split's time goes (medians)",
                    profile_columns, profile, profile_notes)]


def hotswap_section(opts: BenchOptions) -> list[Section]:
    """Signed push to the last ack of 8 follower processes and the leader."""
    from swarmctl.bench.bus_fleet import hotswap_rows

    rounds = opts.rounds
    with _fleet(8, opts.threads) as fleet:
        rows = hotswap_rows(fleet, rounds)
    row = rows[0]
    met = row["swap_max_ms"] < HOTSWAP_TARGET_MS and row["lost"] == row["mixed"] == 0
    notes = [f"{rounds} pushes while the leader decides at 1 kHz; every decision checked "
             "against the policy of the version it reports",
             f"slowest swap {row['swap_max_ms']:.0f} ms, {row['lost']} lost, {row['mixed']} "
             f"mixed (target under {HOTSWAP_TARGET_MS:g} ms, 0, 0): "
             f"{'met' if met else 'MISSED'}"]
    columns = {"vehicles": "vehicles", "pushes": "pushes", "swap_p50_ms": "p50 ms",
               "swap_max_ms": "max ms", "decisions": "decisions", "lost": "lost",
               "mixed": "mixed"}
    return [Section("hotswap", "Policy hot-swap: push to the last ack", columns, rows, notes)]


SECTIONS: dict[str, Callable[[BenchOptions], list[Section]]] = {
    "codec": codec_section, "split": split_section, "hotswap": hotswap_section}
"""The bench's tables by name."""


def _cell(key: str, value: object) -> str:
    if key == "vs_raw_zenoh":
        return f"{value:+.1%}"
    if value is None:
        return "-"
    if isinstance(value, float):
        if key == "in_mb":
            return f"{value:.2f}"
        if key.endswith("_pct"):
            return f"{value:+.1f}"
        return f"{value:,.3f}" if key.endswith("_ms") else f"{value:,.0f}"
    return str(value)


def _print(section: Section, console: Console) -> None:
    table = Table(title=section.title)
    for header in section.columns.values():
        table.add_column(header, justify="left" if header in ("transport", "setup", "stage")
                         else "right")
    for row in section.rows:
        table.add_row(*(_cell(k, row[k]) for k in section.columns))
    console.print(table)
    for note in section.notes:
        console.print(note, highlight=False)


@click.command("bus")
@click.option("--json", "as_json", is_flag=True, help="Print the rows as JSON.")
@click.option("--only", type=click.Choice(sorted(SECTIONS)), multiple=True,
              help="Run only these tables (default: all).")
@click.option("--rounds", type=int, default=5, show_default=True,
              help="Measured rounds per cell; the median round is reported.")
@click.option("--threads", type=int, default=1, show_default=True,
              help="torch threads in every process that runs the model (0: torch's default). "
              "The same in the whole-model baseline and the followers, so the split compares "
              "like with like.")
def bus_bench(as_json: bool, only: tuple[str, ...], rounds: int, threads: int) -> None:
    """Throughput and latency of the zenoh bus between real OS processes on loopback."""
    if rounds < 1:
        raise UserError(f"--rounds must be at least 1, got {rounds}")
    if threads < 0:
        raise UserError(f"--threads must be 0 (torch's default) or more, got {threads}")
    opts = BenchOptions(rounds, threads)
    sections = [s for name in (only or SECTIONS) for s in SECTIONS[name](opts)]
    if as_json:
        click.echo(json.dumps({s.key: {"rows": s.rows, "notes": s.notes} for s in sections},
                              indent=2))
        return
    console = make_console()
    for section in sections:
        _print(section, console)


def register(app: click.Group, bench: click.Group) -> None:
    bench.add_command(bus_bench)
