"""What `swarmctl node` and the controllers that fly its vehicles say to each other (pure).

A node announces every vehicle it serves with a liveliness token. Tokens carry no payload, so
the announcement is the token's last key chunk: compact JSON in base64url. A vehicle and what
it offers then appear and vanish together, and a killed node takes its announcements away
at once. A controller joins a vehicle to its run with a query on the vehicle's join key,
naming the run and the MAVLink ports the vehicle must send to; the reply says yes, or why not.

    swarm/@nodes/<id>/alive/<announcement>   token: id, sysid, MAVLink address, models, ...
    swarm/@nodes/<id>/join                   queryable: JoinRequest -> JoinReply

`@nodes` is a verbatim chunk: no run can be named so (run names are `[A-Za-z0-9_.-]+`) and
no wildcard matches it (`swarm/**` does not), so a run's own watchers never see a node.
"""

from __future__ import annotations

import base64
import binascii
import json
from typing import Any, Final, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from vehicles_sim.bus import keys

VERSION: Final = 1
NODES = f"{keys.ROOT}/@nodes"
MAX_VEHICLE = 249
"""Vehicle i is MAVLink sysid i + 1, and sysids stop at 250 (`vehicles_sim.swarm.MAX_SYSID`)."""
MAX_TOKEN_CHUNK = 1024
"""Longest announcement chunk decoded: a real one is about 250 characters."""


class NodeProtocolError(ValueError):
    """An announcement, join request or reply that does not satisfy its schema."""


def parse_address(text: str, what: str, allow_port_zero: bool = False) -> tuple[str, int]:
    """'HOST:PORT' (an IPv6 host in brackets) -> (host, port); ValueError naming `what`."""
    host, sep, port = text.rpartition(":")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    low = 0 if allow_port_zero else 1
    if (not sep or not host or "/" in host or any(c.isspace() for c in host)
            or not port.isdigit() or not low <= int(port) <= 65535):
        raise ValueError(f"{what} wants HOST:PORT with PORT in {low}..65535, got {text!r}")
    return host, int(port)


def format_address(host: str, port: int) -> str:
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


def parse_ids(text: str) -> tuple[int, ...]:
    """'0-3', '0,2,5' or '0-1,4' -> the vehicle ids, ascending; ValueError on overlaps,
    reversed ranges and ids beyond the sysid range."""
    ids: list[int] = []
    for part in text.split(","):
        first, dash, last = part.strip().partition("-")
        if not first.isdigit() or (dash and not last.isdigit()):
            raise ValueError(f"--ids wants ids or ranges like 0-3,5; got {text!r}")
        lo, hi = int(first), int(last) if dash else int(first)
        if hi < lo:
            raise ValueError(f"--ids: range {part.strip()!r} runs backwards")
        ids.extend(range(lo, hi + 1))
    if len(set(ids)) != len(ids):
        raise ValueError(f"--ids: {text!r} names a vehicle twice")
    if max(ids) > MAX_VEHICLE:
        raise ValueError(f"--ids: vehicle ids run from 0 to {MAX_VEHICLE} (sysid = id + 1)")
    return tuple(sorted(ids))


def id_blocks(ids: tuple[int, ...]) -> list[range]:
    """Sorted ids as runs of consecutive ones: one simulated swarm (one loop) serves each."""
    blocks: list[range] = []
    for i in ids:
        if blocks and blocks[-1].stop == i:
            blocks[-1] = range(blocks[-1].start, i + 1)
        else:
            blocks.append(range(i, i + 1))
    return blocks


def model_tag(name: str, input_size: int) -> str:
    """How a node names a model it holds: 'yolov5s@320'."""
    return f"{name}@{input_size}"


class _Message(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)

    v: Literal[1] = VERSION


class Announcement(_Message):
    """One vehicle a node serves: what a controller needs to fly it and give it work."""

    vehicle: int = Field(ge=0, le=MAX_VEHICLE)
    sysid: int = Field(ge=1, le=MAX_VEHICLE + 1)
    mavlink: str
    """HOST:PORT the vehicle's MAVLink endpoint listens on (UDP)."""
    compute_hz: float = Field(gt=0, allow_inf_nan=False)
    """f_n it offers, cycles per second (the system model's Eq. 11)."""
    models: tuple[str, ...] = Field(min_length=1, max_length=16)
    """The DNNs it holds, as `model_tag` names them."""
    policy_version: int = Field(ge=0)
    """The version of the policy it held when it announced (it announces again on every join
    and leave; 0 is a run's built-in, which every join starts with). A push during the run
    is not re-announced: `swarmctl policy status` reads the running version."""
    speedup: float = Field(gt=0, le=1000, allow_inf_nan=False)
    """Simulated seconds per wall second of its clock: the run must fly at the same."""
    run: str | None = None
    """The run it is joined to; None while free."""

    @field_validator("mavlink")
    @classmethod
    def _address(cls, value: str) -> str:
        parse_address(value, "mavlink")
        return value

    @field_validator("run")
    @classmethod
    def _run(cls, value: str | None) -> str | None:
        return None if value is None else keys.check_run(value)


class DnnJoin(_Message):
    """The run's DNN: the model its tasks split, and the swarm's size (the policy's shapes)."""

    model: str = Field(min_length=1, max_length=64)
    input_size: int = Field(ge=1, le=8192)


class JoinRequest(_Message):
    """A controller asks a vehicle to serve its run and to send MAVLink to its ports."""

    run: str
    vehicles: int = Field(ge=1, le=MAX_VEHICLE + 1)
    """N, the run's swarm size."""
    mavlink: tuple[str, ...] = Field(max_length=4)
    """HOST:PORT each: where the vehicle sends everything from now on (offboard, ground)."""
    dnn: DnnJoin | None = None
    """None: the run flies without DNN tasks, so the vehicle only sends MAVLink."""

    @field_validator("run")
    @classmethod
    def _run(cls, value: str) -> str:
        return keys.check_run(value)

    @field_validator("mavlink")
    @classmethod
    def _addresses(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        for address in value:
            parse_address(address, "mavlink")
        return value


class JoinReply(_Message):
    ok: bool
    error: str | None = Field(default=None, max_length=1000)
    """Why the vehicle refused (None when it joined)."""


def announcement_key(a: Announcement) -> str:
    chunk = base64.urlsafe_b64encode(a.model_dump_json().encode()).decode().rstrip("=")
    return f"{NODES}/{a.vehicle}/alive/{chunk}"


def announcements_pattern() -> str:
    """Matches every announcement of every node on the bus."""
    return f"{NODES}/*/alive/*"


def join_key(vehicle: int) -> str:
    if not 0 <= vehicle <= MAX_VEHICLE:
        raise ValueError(f"vehicle id must be in 0..{MAX_VEHICLE}, got {vehicle}")
    return f"{NODES}/{vehicle}/join"


def decode_announcement_key(key: str) -> Announcement:
    """The announcement a token's key carries; it must name the vehicle its key does."""
    parts = str(key).split("/")
    if len(parts) != 5 or f"{parts[0]}/{parts[1]}" != NODES or parts[3] != "alive":
        raise NodeProtocolError(f"key {key!r} is no node announcement")
    if len(parts[4]) > MAX_TOKEN_CHUNK:
        raise NodeProtocolError(f"announcement of {len(parts[4])} characters, at most "
                                f"{MAX_TOKEN_CHUNK}")
    try:
        data = base64.urlsafe_b64decode(parts[4] + "=" * (-len(parts[4]) % 4))
    except (binascii.Error, ValueError):
        raise NodeProtocolError(f"announcement {parts[4][:40]!r} is not base64url") from None
    a = _decode(Announcement, data, "announcement", ("models",))
    if parts[2] != str(a.vehicle):
        raise NodeProtocolError(f"announcement of vehicle {a.vehicle} under key {key!r}")
    return a


def encode_message(message: JoinRequest | JoinReply) -> bytes:
    return message.model_dump_json().encode()


def decode_join_request(data: bytes) -> JoinRequest:
    return _decode(JoinRequest, data, "join request", ("mavlink",))


def decode_join_reply(data: bytes) -> JoinReply:
    return _decode(JoinReply, data, "join reply", ())


M = TypeVar("M", bound=_Message)


def _decode(cls: type[M], data: bytes, what: str, tuples: tuple[str, ...]) -> M:
    """Parse and validate; every failure is one `NodeProtocolError` line naming the field."""
    try:
        raw: Any = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise NodeProtocolError(f"{what} is not JSON: {exc}") from None
    if not isinstance(raw, dict):
        raise NodeProtocolError(f"{what} must be a JSON object")
    if raw.get("v") != VERSION:
        raise NodeProtocolError(f"{what} version {raw.get('v')!r}, this build reads {VERSION}")
    for name in tuples:  # JSON has no tuples; everything else is strict
        if isinstance(raw.get(name), list):
            raw[name] = tuple(raw[name])
    if isinstance(raw.get("dnn"), dict):
        raw["dnn"] = _validate(DnnJoin, raw["dnn"], f"{what} dnn")
    return _validate(cls, raw, what)


def _validate(cls: type[M], raw: dict[str, Any], what: str) -> M:
    try:
        return cls.model_validate(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise NodeProtocolError(f"{what} field {where!r}: {first['msg']}" if where
                                else f"{what}: {first['msg']}") from None
