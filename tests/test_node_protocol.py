"""What `swarmctl node` announces and how a run joins it: the codecs and checks, no sockets."""

from __future__ import annotations

import base64
import json

import pytest

from swarmctl.dnn.nodes import NodesRequest, missing, problems
from vehicles_sim.bus.nodes import (
    NODES,
    Announcement,
    DnnJoin,
    JoinReply,
    JoinRequest,
    NodeProtocolError,
    announcement_key,
    decode_announcement_key,
    decode_join_reply,
    decode_join_request,
    encode_message,
    id_blocks,
    join_key,
    parse_address,
    parse_ids,
)


def _announcement(vehicle: int = 2, **fields: object) -> Announcement:
    values: dict[str, object] = {
        "vehicle": vehicle, "sysid": vehicle + 1, "mavlink": f"127.0.0.1:{14580 + vehicle}",
        "compute_hz": 15e9, "models": ("yolov5s@320",), "policy_version": 0, "speedup": 50.0}
    return Announcement(**{**values, **fields})


def _key_of(raw: dict[str, object], vehicle: object = 2) -> str:
    chunk = base64.urlsafe_b64encode(json.dumps(raw).encode()).decode().rstrip("=")
    return f"{NODES}/{vehicle}/alive/{chunk}"


def test_an_announcement_round_trips_through_its_token_key() -> None:
    a = _announcement(run="demo-0123abcd")
    key = announcement_key(a)
    assert key.startswith("swarm/@nodes/2/alive/") and "=" not in key
    assert decode_announcement_key(key) == a


@pytest.mark.parametrize(("change", "reason"), [
    ({"v": 2}, "version 2"),
    ({"extra": 1}, "'extra'"),
    ({"sysid": 0}, "'sysid'"),
    ({"mavlink": "127.0.0.1"}, "HOST:PORT"),
    ({"mavlink": "host/x:1"}, "HOST:PORT"),
    ({"models": []}, "'models'"),
    ({"compute_hz": "fast"}, "'compute_hz'"),
    ({"run": "a/b"}, "run name"),
    ({"policy_version": -1}, "'policy_version'"),
])
def test_a_malformed_announcement_is_refused_naming_the_field(change: dict[str, object],
                                                              reason: str) -> None:
    raw = {**json.loads(_announcement().model_dump_json()), **change}
    with pytest.raises(NodeProtocolError, match=reason):
        decode_announcement_key(_key_of(raw))


def test_an_announcement_must_name_the_vehicle_its_key_does() -> None:
    raw = json.loads(_announcement(vehicle=2).model_dump_json())
    with pytest.raises(NodeProtocolError, match="vehicle 2 under key"):
        decode_announcement_key(_key_of(raw, vehicle=3))


@pytest.mark.parametrize("key", [
    "swarm/demo/vehicle/0/alive", f"{NODES}/0/alive", f"{NODES}/0/join/x",
    f"{NODES}/0/alive/!!notbase64", f"{NODES}/0/alive/" + "A" * 2000,
    f"{NODES}/0/alive/" + base64.urlsafe_b64encode(b"[1, 2]").decode(),
])
def test_keys_that_are_no_announcement_are_refused(key: str) -> None:
    with pytest.raises(NodeProtocolError):
        decode_announcement_key(key)


def test_join_requests_and_replies_round_trip_and_refuse_bad_fields() -> None:
    request = JoinRequest(run="demo-0123abcd", vehicles=4,
                          mavlink=("10.0.0.1:14542", "10.0.0.1:14550"),
                          dnn=DnnJoin(model="yolov5s", input_size=320))
    assert decode_join_request(encode_message(request)) == request
    no_dnn = JoinRequest(run="x", vehicles=1, mavlink=())
    assert decode_join_request(encode_message(no_dnn)).dnn is None
    refused = JoinReply(ok=False, error="vehicle 1 is flying run y")
    assert decode_join_reply(encode_message(refused)) == refused
    raw = json.loads(encode_message(request))
    for change, reason in (({"run": "a b"}, "run name"), ({"mavlink": ["nowhere"]}, "HOST:PORT"),
                           ({"dnn": {"v": 1, "model": "m", "input_size": "320"}}, "input_size"),
                           ({"vehicles": 0}, "'vehicles'")):
        with pytest.raises(NodeProtocolError, match=reason):
            decode_join_request(json.dumps({**raw, **change}).encode())
    with pytest.raises(NodeProtocolError, match="not JSON"):
        decode_join_reply(b"\xff")
    assert join_key(7) == "swarm/@nodes/7/join"


@pytest.mark.parametrize(("text", "ids"), [
    ("0-3", (0, 1, 2, 3)), ("5", (5,)), ("4,0,2", (0, 2, 4)), ("0-1, 6-7", (0, 1, 6, 7)),
    ("249", (249,)),
])
def test_ids_are_ranges_or_lists(text: str, ids: tuple[int, ...]) -> None:
    assert parse_ids(text) == ids


@pytest.mark.parametrize(("text", "reason"), [
    ("", "ranges like"), ("a", "ranges like"), ("-1", "ranges like"), ("3-1", "backwards"),
    ("0-2,2", "twice"), ("250", "0 to 249"), ("1-", "ranges like"),
])
def test_bad_ids_are_refused_with_the_reason(text: str, reason: str) -> None:
    with pytest.raises(ValueError, match=reason):
        parse_ids(text)


def test_consecutive_ids_share_a_block() -> None:
    assert id_blocks((0, 1, 2, 5, 7, 8)) == [range(0, 3), range(5, 6), range(7, 9)]


def test_addresses_parse_with_their_port_rules() -> None:
    assert parse_address("10.0.0.2:14550", "--gcs") == ("10.0.0.2", 14550)
    assert parse_address("[::1]:7", "--gcs") == ("::1", 7)
    assert parse_address("127.0.0.1:0", "--mavlink-listen", allow_port_zero=True) == (
        "127.0.0.1", 0)
    for bad in ("127.0.0.1:0", "127.0.0.1", ":14550", "host:65536", "a b:1"):
        with pytest.raises(ValueError, match="--gcs wants HOST:PORT"):
            parse_address(bad, "--gcs")


def test_the_run_names_every_vehicle_that_cannot_fly_it() -> None:
    dnn = DnnJoin(model="yolov5s", input_size=320)
    found = {0: [_announcement(0)],
             1: [_announcement(1), _announcement(1, mavlink="10.0.0.9:14581")],
             2: [_announcement(2, sysid=7)],
             3: [_announcement(3, run="other-run", models=("alexnet@224",), speedup=10.0)]}
    assert missing(6, found) == [4, 5]
    assert problems(4, found, 50.0, dnn) == [
        "vehicle 1 is announced by more than one node (10.0.0.9:14581, 127.0.0.1:14581): "
        "stop all but one",
        "vehicle 2 announces MAVLink sysid 7, not 3",
        "vehicle 3 is flying run other-run",
        "vehicle 3 holds alexnet@224, not this run's yolov5s@320 (swarmctl node --model)",
        "vehicle 3 runs at speed-up 10, this run at 50 (--speedup)",
    ]
    assert problems(1, found, 50.0, None) == []


def test_a_joined_vehicle_sends_to_its_own_offboard_port_and_the_ground_port() -> None:
    request = NodesRequest(timeout_s=5, speedup=50, host="10.0.0.1", base_port=14540,
                           gcs_port=14550)
    assert request.sends_to(3) == ("10.0.0.1:14543", "10.0.0.1:14550")
