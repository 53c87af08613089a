"""Broken mission files: each gives one clear MissionFileError (exit code 2), never a traceback.

Hand-broken cases enumerate every field with values that must be refused; hypothesis adds
random bytes, random text and random values at random fields. `load_mission`/`parse_mission`
take most cases (a subprocess each would be too slow); a sample goes through the real
`swarmctl validate` process.
"""

from __future__ import annotations

import copy
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarmctl.errors import MissionFileError
from swarmctl.mission.files import (
    MAX_MISSION_BYTES,
    MAX_TARGETS,
    Mission,
    load_mission,
    parse_mission,
)

ROOT = Path(__file__).resolve().parents[1]
NAME = "broken.yaml"

VALID: dict[str, Any] = {
    "name": "fuzz",
    "origin": {"lat": 47.397742, "lon": 8.545594, "alt_m": 488.0},
    "altitude_m": 120.0,
    "speed_mps": 20.0,
    "swarm": {"vehicles": 9, "formation": "v", "spacing_m": 30.0},
    "planner": {"method": "randomized-greedy", "k": 5, "theta": 0.5, "rho": 0.5,
                "processing_rate_gb_per_min": 10.0, "restarts": 64, "seed": 1,
                "refine": True, "time_limit_s": 2.0},
    "targets": [
        {"id": "T1", "east_m": 1200.0, "north_m": -3400.0, "task_gb": 35.0},
        {"id": "T2", "lat": 47.41, "lon": 8.55, "task_gb": 0.0},
    ],
}
NAN, INF = float("nan"), float("inf")
NOT_NUMBERS = [None, "abc", [], {}, True, NAN, INF, -INF]
POSITIVE = [*NOT_NUMBERS, 0.0, -1.0, -1e9]
BAD: dict[tuple[Any, ...], list[Any]] = {
    ("name",): [None, 5, 1.5, [], {}, "", "n" * 129, True],
    ("origin",): [None, "home", [], 5],
    ("origin", "lat"): [*NOT_NUMBERS, 90.5, -91, 1e300],
    ("origin", "lon"): [*NOT_NUMBERS, 180.01, -200],
    ("origin", "alt_m"): [*NOT_NUMBERS[1:], 1e308, -1e4],
    ("altitude_m",): [*POSITIVE, 10001.0, 1e-300],
    ("speed_mps",): [*POSITIVE, 100.5, 1e-300, 0.05],
    ("swarm",): [None, 9, [], "nine"],
    ("swarm", "vehicles"): [None, 0, -3, 251, 10**12, 1.5, "9", True, NAN],
    ("swarm", "formation"): [None, "circle", 3, [], ""],
    ("swarm", "spacing_m"): [*POSITIVE, 1e308, 0.5],
    ("planner",): [None, "fast", 3, []],
    ("planner", "method"): [None, "genetic", 1, ""],
    ("planner", "k"): [None, 0, -1, 1001, 2.5, "5", False],
    ("planner", "theta"): [*NOT_NUMBERS, -0.1, 1e308],
    ("planner", "rho"): [*NOT_NUMBERS, -1, 1e308],
    ("planner", "processing_rate_gb_per_min"): [*POSITIVE, 1e-300, 1e308],
    ("planner", "restarts"): [None, 0, -5, 100001, 1.0, "64"],
    ("planner", "seed"): [None, -1, 0.5, "1", [1]],
    ("planner", "refine"): [None, "yes", 1, 0, "true"],
    ("planner", "time_limit_s"): [*POSITIVE, 1e308, 1e-300],
    ("targets",): [None, [], "T1", {}, 5, [None], [5], ["T1"]],
    ("targets", 0, "id"): [None, 7, "", "x" * 65, []],
    ("targets", 0, "task_gb"): [*NOT_NUMBERS, -0.001, -80, 1e6 + 1],
    ("targets", 0, "east_m"): [*NOT_NUMBERS[1:], None, 1e308, 100_001.0, -1e7],
    ("targets", 0, "north_m"): [*NOT_NUMBERS[1:], None, 1e308, -100_001.0],
    ("targets", 1, "lat"): [*NOT_NUMBERS[1:], None, 95.0],
    ("targets", 1, "lon"): [*NOT_NUMBERS[1:], None, -181.0],
}
REQUIRED = [("name",), ("origin",), ("origin", "lat"), ("origin", "lon"), ("altitude_m",),
            ("speed_mps",), ("swarm",), ("swarm", "vehicles"), ("targets",), ("targets", 0, "id"),
            ("targets", 0, "task_gb"), ("targets", 0, "east_m"), ("targets", 1, "lon")]


def mutate(path: tuple[Any, ...], value: Any, delete: bool = False) -> dict[str, Any]:
    doc = copy.deepcopy(VALID)
    node = doc
    for part in path[:-1]:
        node = node[part]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


def expect_error(text: str | bytes) -> MissionFileError:
    with pytest.raises(MissionFileError) as info:
        parse_mission(text, NAME)
    err = info.value
    msg = str(err)
    assert msg.startswith(NAME) and "\n" not in msg and len(msg) < 400
    assert err.reason and "Traceback" not in msg
    return err


def field_of(path: tuple[Any, ...]) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")


def test_the_valid_base_parses() -> None:
    assert isinstance(parse_mission(yaml.safe_dump(VALID), NAME), Mission)


CASES = [(path, v) for path, values in BAD.items() for v in values]


@pytest.mark.parametrize(("path", "value"), CASES, ids=[f"{field_of(p)}={v!r}"[:60]
                                                        for p, v in CASES])
def test_bad_value_names_the_field_and_line(path: tuple[Any, ...], value: Any) -> None:
    err = expect_error(yaml.safe_dump(mutate(path, value), sort_keys=False))
    assert err.field is not None and err.field.startswith(field_of(path[:1]))
    assert err.line is not None


@pytest.mark.parametrize("path", REQUIRED, ids=[field_of(p) for p in REQUIRED])
def test_missing_required_field(path: tuple[Any, ...]) -> None:
    err = expect_error(yaml.safe_dump(mutate(path, None, delete=True), sort_keys=False))
    assert err.field is not None and err.field.startswith(field_of(path[:1]))


HAND_BROKEN: list[tuple[str, str | bytes, str]] = [
    ("duplicate id", yaml.safe_dump(mutate(("targets", 1, "id"), "T1")), "duplicate target id"),
    ("unknown field", yaml.safe_dump({**VALID, "spead_mps": 3}), "unknown field"),
    ("unknown nested", yaml.safe_dump(mutate(("swarm", "vehicels"), 3)), "unknown field"),
    ("both positions", yaml.safe_dump(mutate(("targets", 0, "lat"), 47.0)), "either"),
    ("no position", yaml.safe_dump(mutate(("targets", 0), {"id": "T1", "task_gb": 1.0})),
     "either"),
    ("huge W", yaml.safe_dump({k: v for k, v in VALID.items() if k != "targets"}) + "targets:\n"
     + "".join(f"  - {{id: T{i}, east_m: 1, north_m: 1, task_gb: 1}}\n"
               for i in range(MAX_TARGETS + 1)), "at most"),
    ("empty file", "", "empty"),
    ("a list", "- 1\n- 2\n", "got list"),
    ("a scalar", "42\n", "got int"),
    ("tab indent", "name: x\n\torigin: 3\n", "not valid YAML"),
    ("unclosed flow", "name: x\norigin: {lat: 1, lon: 2\n", "not valid YAML"),
    ("bad utf-8", b"name: \xff\xfe\n", "not UTF-8"),
    ("binary", bytes(range(256)), "not UTF-8"),
    ("nul bytes", "name: a\x00b\n", "not valid YAML"),
    ("python tag", "name: !!python/object:os.system x\n", "not valid YAML"),
    ("deep nesting", "[" * 5000 + "]" * 5000, "not valid YAML"),
    ("nan literal", yaml.safe_dump(VALID).replace("speed_mps: 20.0", "speed_mps: .nan"),
     "finite"),
    ("duplicate key", yaml.safe_dump(VALID) + "speed_mps: 30.0\n", "duplicate key 'speed_mps'"),
    ("nested duplicate", yaml.safe_dump(VALID).replace("  k: 5\n", "  k: 5\n  k: 6\n"),
     "duplicate key 'k'"),
    ("alias bomb", "a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a]\n"
     "c: &c [*b, *b, *b, *b, *b, *b, *b, *b]\nd: &d [*c, *c, *c, *c, *c, *c, *c, *c]\n"
     "name: [*d, *d, *d, *d, *d, *d, *d, *d]\n", "more than 16 alias uses"),
    # Issue 17, case 10: 1e308 and 1e-300 validated, then crashed or hung the run.
    ("restarts x targets", yaml.safe_dump(mutate(("planner", "restarts"), 100_000))
     .replace("targets:\n", "targets:\n" + "".join(
         f"- {{id: X{i}, east_m: {i}, north_m: 0, task_gb: 1}}\n" for i in range(101)), 1),
     "restarts x targets"),
    # Issue 17, case 11: reached at t = 25 s from the other pole; 6 390 km for 10 000 km.
    ("pole to pole", yaml.safe_dump({**mutate(("origin",), {"lat": 90.0, "lon": 0.0}),
                                     "targets": [{"id": "S", "lat": -90.0, "lon": 0.0,
                                                  "task_gb": 1.0}]}),
     "target 'S' is 12713.5 km from the origin"),
    ("10 000 km east", yaml.safe_dump(mutate(("targets", 1), {
        "id": "far", "lat": 0.0, "lon": 98.6, "task_gb": 1.0})), "target 'far' is"),
    ("diagonal beyond", yaml.safe_dump(mutate(("targets", 0), {
        "id": "d", "east_m": 80_000.0, "north_m": 80_000.0, "task_gb": 1.0})),
     "target 'd' is 113.1 km"),
    # Issue 17, case 8: these looped in the duplicate-key walk, or ran 16 s of CPU.
    ("recursive anchor", "targets: &a [*a]\n", "refers to its own anchor"),
    ("recursive mapping", "swarm: &s {inner: *s}\n", "refers to its own anchor"),
    ("billion laughs", "l0: &l0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n" + "".join(
        f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]\n" for i in range(1, 9)),
     "more than 16 alias uses"),
]


@pytest.mark.parametrize(("text", "expect"), [(t, e) for _, t, e in HAND_BROKEN],
                         ids=[n for n, _, _ in HAND_BROKEN])
def test_hand_broken(text: str | bytes, expect: str) -> None:
    assert expect in str(expect_error(text))


def test_case_count_is_over_200() -> None:
    assert len(CASES) + len(REQUIRED) + len(HAND_BROKEN) >= 200


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=300))
def test_random_bytes_never_crash(raw: bytes) -> None:
    expect_error(raw)


scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=8))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=3)
                      | st.dictionaries(st.text(max_size=5), inner, max_size=3), max_leaves=6)


@settings(max_examples=150, deadline=None)
@given(st.sampled_from(sorted(BAD, key=field_of)), values)
def test_random_values_at_fields_give_a_mission_or_one_clear_error(
        path: tuple[Any, ...], value: Any) -> None:
    text = yaml.safe_dump(mutate(path, value), sort_keys=False)
    try:
        mission = parse_mission(text, NAME)
    except MissionFileError as err:
        assert str(err).startswith(NAME) and "\n" not in str(err)
        return
    assert all(math.isfinite(x) for x in (mission.altitude_m, mission.speed_mps))


def test_sample_through_the_real_cli(tmp_path: Path) -> None:
    sample = [yaml.safe_dump(mutate(("targets", 0, "task_gb"), -4.0)),
              yaml.safe_dump(mutate(("targets", 1, "id"), "T1")),
              yaml.safe_dump(mutate(("swarm", "vehicles"), 0)),
              "name: [unclosed\n", b"\x89PNG\r\n\x1a\n\x00\x00"]
    for i, text in enumerate(sample):
        path = tmp_path / f"bad{i}.yaml"
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        res = subprocess.run([sys.executable, "-m", "swarmctl", "validate", str(path)],
                             capture_output=True, text=True, cwd=ROOT)
        assert res.returncode == 2, res.stdout
        assert "Traceback" not in res.stderr
        assert str(path) in res.stderr and len(res.stderr.strip().splitlines()) <= 2


def test_a_few_aliases_are_still_a_mission() -> None:
    text = yaml.safe_dump(VALID).replace("task_gb: 35.0", "task_gb: &size 35.0", 1)
    text = text.replace("task_gb: 0.0", "task_gb: *size")
    assert "*size" in text
    mission = parse_mission(text)
    assert [t.task_gb for t in mission.targets] == [35.0, 35.0]


def test_only_a_regular_file_of_bounded_size_is_read(tmp_path: Path) -> None:
    """Issue 17, case 8: a FIFO as the mission hung, /dev/zero ran out of memory."""
    fifo = tmp_path / "mission.fifo"
    os.mkfifo(fifo)
    with pytest.raises(MissionFileError, match="not a regular file"):
        load_mission(fifo)
    with pytest.raises(MissionFileError, match="not a regular file"):
        load_mission("/dev/zero")
    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * (MAX_MISSION_BYTES + 1))
    with pytest.raises(MissionFileError, match="a mission file holds at most"):
        load_mission(big)


def test_a_target_given_in_lat_lon_is_flown_to_where_it_is() -> None:
    """Issue 17, case 11: near the edge of the allowed radius the flat frame puts a plane
    point 12 m from the ground point; the waypoint is the ground point."""
    from pymap3d.vincenty import vdist, vreckon

    from swarmctl.mission.builder import vehicle_items
    from swarmctl.planner.routes import plan

    o = VALID["origin"]
    far = [vreckon(o["lat"], o["lon"], 99_000.0, bearing) for bearing in (10.0, 135.0, 250.0)]
    doc = {**VALID, "targets": [{"id": f"F{i}", "lat": float(lat), "lon": float(lon),
                                 "task_gb": 1.0} for i, (lat, lon) in enumerate(far)]}
    mission = parse_mission(yaml.safe_dump(doc))
    route = plan(mission)
    items = vehicle_items(route, mission)
    for stop, item in zip(route.stops, items[1:-1], strict=True):
        lat, lon = far[int(stop.id[1:])]
        metres, _ = vdist(float(lat), float(lon), item.x / 1e7, item.y / 1e7)
        assert float(metres) < 0.5, (stop.id, float(metres))
