"""Mission files: YAML read with a safe loader, validated into typed objects (SI units).

Every error names the file, the field and, where YAML knows it, the line: see `load_mission`.
The schema is documented field by field in docs/mission-files.md.
"""

from __future__ import annotations

import json
import math
import stat
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_core import ErrorDetails

from swarmctl.errors import MissionFileError
from swarmctl.mission.geo import geodetic_to_enu
from vehicles_sim.mission import DEFAULT_CAPACITY

UPLOAD_EXTRA_ITEMS = 4
"""Items each vehicle's upload holds beside one waypoint per target: the home slot, the
takeoff, the DO_CHANGE_SPEED and the RTL (`upload.upload_plan`)."""
MAX_TARGETS = DEFAULT_CAPACITY - UPLOAD_EXTRA_ITEMS
"""Every vehicle flies every target, and stores at most `DEFAULT_CAPACITY` mission items (the
simulated vehicles' limit; ArduCopter on a Pixhawk holds about 700, PX4 500 in RAM or 2 000
on an SD card): a longer mission is refused here, with the reason, not by every vehicle."""
MAX_MISSION_BYTES = 1024 * 1024
"""Largest mission file read: 1 000 targets take about 0.1 MB. Parsing is what costs: libyaml
builds its node tree at about 3 s a MiB here, so a file of the old 8 MiB cap took 38 s to be
refused for its target count."""
MAX_RANGE_M = 100_000.0
"""Farthest a target may lie from the origin (straight-line distance). The planner measures
in the flat east/north frame at the origin and the vehicles fly lat/lon waypoints; at 100 km
the two disagree by about 12 m (the frame's error grows with the cube of the distance), and a
target on the far side of the Earth has no place in that frame at all."""
MAX_PLAN_CELLS = 10_000_000
"""Largest restarts x targets: Algorithm 1 runs its restarts side by side in a few
(restarts, W) integer arrays (80 MB each at this bound)."""
MAX_ALIASES = 16
"""Alias uses allowed: L levels of k aliases expand a value k^L times, at most ~340x here."""

GB = 1e9
"""Task sizes are decimal gigabytes (the paper's 'GB'), 1e9 bytes."""

class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


class Origin(_Strict):
    lat: Annotated[float, Field(ge=-90, le=90)]
    lon: Annotated[float, Field(ge=-180, le=180)]
    alt_m: Annotated[float, Field(ge=-500, le=9000)] = 0.0
    """Home altitude above the ellipsoid (AMSL as the vehicles report it)."""


Formation = Literal["line", "v", "grid"]


class Swarm(_Strict):
    vehicles: Annotated[int, Field(ge=1, le=250)]
    """N, the number of UAVs; the first (sysid 1) is the leader."""
    formation: Formation = "v"
    """Follower placement around the leader while flying the route."""
    spacing_m: Annotated[float, Field(ge=1, le=1000)] = 30.0
    """Distance between neighbouring vehicles in the formation."""


PlannerMethod = Literal["randomized-greedy", "greedy", "reference", "best"]


class Planner(_Strict):
    method: PlannerMethod = "randomized-greedy"
    k: Annotated[int, Field(ge=1, le=1000)] = 5
    """Number of random unvisited candidates scored at each step (Algorithm 1)."""
    theta: Annotated[float, Field(ge=0, le=1000)] = 0.5
    """Weight of distance in F = theta*D_total + rho*Delta_t (Eq. 25)."""
    rho: Annotated[float, Field(ge=0, le=1000)] = 0.5
    """Weight of the time slack Delta_t in F (Eq. 25)."""
    processing_rate_gb_per_min: Annotated[float, Field(ge=0.001, le=1e6)] = 10.0
    """upsilon_q, the swarm's average processing rate (Table II: 10 GB/min)."""
    restarts: Annotated[int, Field(ge=1, le=100000)] = 64
    seed: Annotated[int, Field(ge=0)] = 1
    refine: bool = True
    """Apply iterated local search on F after the randomized greedy construction."""
    time_limit_s: Annotated[float, Field(ge=0.01, le=3600)] = 2.0
    """Wall-clock budget of `best` and of the reference solver."""

    @property
    def processing_rate_bytes_per_s(self) -> float:
        return self.processing_rate_gb_per_min * GB / 60.0


PROFILED_MODELS = {("yolov5s", 320), ("yolov5s", 640), ("alexnet", 224), ("vgg16", 224)}
"""(model, input side) pairs with a shipped profile, which the system model needs."""


class Bus(_Strict):
    """The zenoh bus and the DNN tasks run over it (docs/dnn-stage.md)."""

    connect: str | None = None
    """A zenoh router, `tcp/HOST:PORT`; none = peer mode on loopback (no router)."""
    model: Literal["yolov5s", "alexnet", "vgg16"] = "yolov5s"
    """kappa, the DNN every task runs."""
    input_size: Annotated[int, Field(gt=0)] = 320
    """Side of the square input tensor."""
    tasks_per_target: Annotated[int, Field(ge=0, le=100)] = 2
    """DNN tasks the leader issues from the data collected at each target."""

    @model_validator(mode="after")
    def _known(self) -> Bus:
        if (self.model, self.input_size) not in PROFILED_MODELS:
            known = ", ".join(f"{m}@{s}" for m, s in sorted(PROFILED_MODELS))
            raise ValueError(f"no profile for {self.model}@{self.input_size}; known: {known}")
        if self.connect is not None:
            proto, _, rest = self.connect.partition("/")
            host, _, port = rest.rpartition(":")
            if proto != "tcp" or not host or not port.isdigit() or not 0 < int(port) < 65536:
                raise ValueError(f"connect {self.connect!r} is not of the form tcp/HOST:PORT")
        return self


class Target(_Strict):
    id: Annotated[str, Field(min_length=1, max_length=64)]
    task_gb: Annotated[float, Field(ge=0, le=1e6)]
    """Data collected at the target, in GB (the paper's L_q)."""
    east_m: Annotated[float, Field(ge=-MAX_RANGE_M, le=MAX_RANGE_M)] | None = None
    north_m: Annotated[float, Field(ge=-MAX_RANGE_M, le=MAX_RANGE_M)] | None = None
    lat: Annotated[float, Field(ge=-90, le=90)] | None = None
    lon: Annotated[float, Field(ge=-180, le=180)] | None = None

    @model_validator(mode="after")
    def _one_position(self) -> Target:
        local = self.east_m is not None or self.north_m is not None
        geo = self.lat is not None or self.lon is not None
        if local == geo:
            raise ValueError("give either east_m and north_m, or lat and lon")
        if local and (self.east_m is None or self.north_m is None):
            raise ValueError("east_m and north_m go together")
        if geo and (self.lat is None or self.lon is None):
            raise ValueError("lat and lon go together")
        return self

    @property
    def task_bytes(self) -> float:
        return self.task_gb * GB


class Mission(_Strict):
    """A validated mission; target positions are resolved to the local east/north frame."""

    name: Annotated[str, Field(min_length=1, max_length=128)]
    origin: Origin
    altitude_m: Annotated[float, Field(ge=1, le=10000)]
    """Flight altitude relative to home."""
    speed_mps: Annotated[float, Field(ge=0.1, le=100)]
    """nu, cruise ground speed."""
    swarm: Swarm
    planner: Planner = Planner()
    bus: Bus = Bus()
    targets: Annotated[list[Target], Field(min_length=1)]

    @field_validator("targets", mode="before")
    @classmethod
    def _fits_the_vehicles(cls, targets: object) -> object:
        if isinstance(targets, list) and len(targets) > MAX_TARGETS:
            raise ValueError(
                f"{len(targets)} targets; at most {MAX_TARGETS}: every vehicle flies them all "
                f"and stores at most {DEFAULT_CAPACITY} mission items, {UPLOAD_EXTRA_ITEMS} of "
                f"them besides the waypoints (docs/mission-files.md)")
        return targets

    @model_validator(mode="after")
    def _unique_ids(self) -> Mission:
        seen: set[str] = set()
        for t in self.targets:
            if t.id in seen:
                raise ValueError(f"duplicate target id '{t.id}'")
            seen.add(t.id)
        return self

    @model_validator(mode="after")
    def _within_reach(self) -> Mission:
        for t, (e, n, u) in zip(self.targets, self._enu(), strict=True):
            away = math.sqrt(e * e + n * n + u * u)
            if away > MAX_RANGE_M:
                raise ValueError(f"target '{t.id}' is {away / 1000:.1f} km from the origin; at "
                                 f"most {MAX_RANGE_M / 1000:.0f} km (docs/mission-files.md)")
        cells = self.planner.restarts * len(self.targets)
        if cells > MAX_PLAN_CELLS:
            raise ValueError(f"planner.restarts x targets is {cells}; at most {MAX_PLAN_CELLS} "
                             f"(at {len(self.targets)} targets, restarts up to "
                             f"{MAX_PLAN_CELLS // len(self.targets)})")
        return self

    def _enu(self) -> list[tuple[float, float, float]]:
        """(east, north, up) of every target in the origin's frame, at the origin's height."""
        o = self.origin
        out = []
        for t in self.targets:
            if t.east_m is not None and t.north_m is not None:
                out.append((t.east_m, t.north_m, 0.0))
            else:
                assert t.lat is not None and t.lon is not None  # Target's own validator
                out.append(geodetic_to_enu(t.lat, t.lon, o.alt_m, o.lat, o.lon, o.alt_m))
        return out

    def target_positions(self) -> list[tuple[float, float]]:
        """(east_m, north_m) of every target, in file order."""
        return [(e, n) for e, n, _ in self._enu()]


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission file, raising MissionFileError (never anything else).

    Only a regular file of at most `MAX_MISSION_BYTES` is read: a FIFO or a device would
    hang or fill memory before the parser could say no."""
    path = Path(path)
    name = str(path)
    try:
        info = path.stat()
        if not stat.S_ISREG(info.st_mode):
            raise MissionFileError(name, "not a regular file")
        if info.st_size > MAX_MISSION_BYTES:
            raise MissionFileError(name, f"{info.st_size} bytes; a mission file holds at most "
                                         f"{MAX_MISSION_BYTES}")
        with path.open("rb") as fh:
            raw = fh.read(MAX_MISSION_BYTES + 1)
    except OSError as exc:
        raise MissionFileError(name, f"cannot read file ({exc.strerror or exc})") from None
    if len(raw) > MAX_MISSION_BYTES:
        raise MissionFileError(name, f"more than {MAX_MISSION_BYTES} bytes")
    return parse_mission(raw, name)


_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's safe loader where PyYAML has it (much faster on files with thousands of targets)."""


def _check_nodes(root: yaml.Node, name: str) -> None:
    """Refuse what YAML allows and a mission file must not: a later key silently replacing
    an earlier one, an alias inside its own anchor (a cycle: `targets: &a [*a]`), and more
    than `MAX_ALIASES` alias uses (each one copies its anchor's value, so a few nested ones
    grow a small file exponentially: the "billion laughs"). Every node is visited once."""
    on_path: set[int] = set()
    done: set[int] = set()
    aliases = 0
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, leaving = stack.pop()
        if leaving:
            on_path.discard(id(node))
            done.add(id(node))
            continue
        if id(node) in on_path:
            raise MissionFileError(name, "an alias refers to its own anchor (recursive)",
                                   line=node.start_mark.line + 1)
        if id(node) in done:
            aliases += 1
            if aliases > MAX_ALIASES:
                raise MissionFileError(name, f"more than {MAX_ALIASES} alias uses",
                                       line=node.start_mark.line + 1)
            continue
        on_path.add(id(node))
        stack.append((node, True))
        if isinstance(node, yaml.MappingNode):
            seen: set[str] = set()
            for key, value in node.value:
                if isinstance(key, yaml.ScalarNode):
                    if key.value in seen:
                        raise MissionFileError(name, f"duplicate key '{key.value}'",
                                               line=key.start_mark.line + 1)
                    seen.add(key.value)
                stack.append((value, False))
        elif isinstance(node, yaml.SequenceNode):
            stack.extend((child, False) for child in node.value)


def parse_mission(raw: bytes | str, name: str = "<mission>") -> Mission:
    """Validate mission YAML given as bytes or text; `name` is used in error messages."""
    if isinstance(raw, bytes):
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise MissionFileError(name, f"not UTF-8 text (byte {exc.start})") from None
    else:
        text = raw
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is not None:
            _check_nodes(node, name)
        data = loader.construct_document(node) if node is not None else None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        line = mark.line + 1 if mark is not None else None
        raise MissionFileError(name, f"not valid YAML: {problem}", line=line) from None
    except RecursionError:
        raise MissionFileError(name, "not valid YAML: nesting too deep") from None
    finally:
        loader.dispose()
    if not isinstance(data, dict):
        kind = "empty" if data is None else type(data).__name__
        raise MissionFileError(name, f"expected a mapping of fields at the top, got {kind}",
                               line=1)
    try:
        return Mission.model_validate(data)
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        loc = tuple(err["loc"])
        field = _dotted(loc) or None
        raise MissionFileError(name, _message(err), field=field, line=_line_of(node, loc)) from None


def _dotted(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _message(err: ErrorDetails) -> str:
    msg = str(err["msg"])
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    if err["type"] == "extra_forbidden":
        return "unknown field (check the spelling; see docs/mission-files.md)"
    if err["type"] == "missing":
        return "required field is missing"
    value = err.get("input")
    if isinstance(value, float) and not math.isfinite(value):
        return f"must be a finite number, got {value}"
    return msg


def _line_of(node: yaml.Node | None, loc: tuple[int | str, ...]) -> int | None:
    """1-based line of the deepest YAML node along `loc` (the field, or its parent if missing)."""
    if node is None:
        return None
    line = node.start_mark.line + 1
    for part in loc:
        child = None
        if isinstance(node, yaml.MappingNode):
            for key, value in node.value:
                if isinstance(key, yaml.ScalarNode) and key.value == part:
                    child = value
                    break
        elif (isinstance(node, yaml.SequenceNode) and isinstance(part, int)
              and 0 <= part < len(node.value)):
            child = node.value[part]
        if child is None:
            break
        node = child
        line = node.start_mark.line + 1
    return line


def _flow(values: Mapping[str, object]) -> str:
    parts = []
    for key, value in values.items():
        text = json.dumps(value) if isinstance(value, str) else repr(value)
        parts.append(f"{key}: {text.lower() if isinstance(value, bool) else text}")
    return "{" + ", ".join(parts) + "}"


def to_yaml(mission: Mission, comment: str = "") -> str:
    """Mission file text for `mission`, one target per line; `parse_mission` reads it back."""
    lines = [f"# {c}" if c else "#" for c in comment.splitlines()]
    lines.append(f"name: {json.dumps(mission.name)}")
    lines.append(f"origin: {_flow(mission.origin.model_dump())}")
    lines.append(f"altitude_m: {mission.altitude_m!r}")
    lines.append(f"speed_mps: {mission.speed_mps!r}")
    lines.append(f"swarm: {_flow(mission.swarm.model_dump())}")
    lines.append(f"planner: {_flow(mission.planner.model_dump())}")
    if mission.bus != Bus():
        lines.append(f"bus: {_flow(mission.bus.model_dump(exclude_none=True))}")
    lines.append("targets:")
    for t in mission.targets:
        fields = t.model_dump(exclude_none=True)
        fields["task_gb"] = fields.pop("task_gb")
        lines.append(f"  - {_flow(fields)}")
    return "\n".join(lines) + "\n"
