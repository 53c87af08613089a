"""Stage traces: every stage's instants travel with the tensors to the leader."""

from __future__ import annotations

import json
import queue
import struct
import time

import pytest
import torch

from policies.env.assignment import Assignment
from policies.models import build_model
from swarmctl.dnn.submit import Submitter
from vehicles_sim.bus import keys
from vehicles_sim.bus.assignment import AssignmentMsg
from vehicles_sim.bus.codec import (
    CodecError,
    StageTrace,
    TensorFrame,
    decode_tensors,
    encode_tensors,
)
from vehicles_sim.bus.config import free_tcp_endpoint, peer_config
from vehicles_sim.bus.session import declare_subscriber, open_session
from vehicles_sim.compute.compute_node import ComputeNode

RUN = "trace-test"
pytestmark = pytest.mark.filterwarnings("ignore:The given buffer is not writable")


def test_trace_round_trips_exactly_and_a_frame_without_one_has_none() -> None:
    trace = (StageTrace(1, 10.5, 10.75, 11.0, 11.125), StageTrace(3, 12.0, 12.25, 12.5, 14.0))
    frame = TensorFrame("t", 2, "9", {"x": torch.arange(4.0)}, trace)
    got = decode_tensors(encode_tensors(frame))
    assert got.trace == trace
    assert [t.compute_s for t in got.trace] == [0.125, 1.5]
    plain = TensorFrame("t", 0, "0", {"x": torch.ones(1)})
    assert decode_tensors(encode_tensors(plain)).trace == ()


@pytest.mark.parametrize("trace, reason", [
    ({"vehicle": 1}, "trace must be a list"),
    (["x"], "trace entry must be an object"),
    ([{"vehicle": 1, "arrived": 1.0, "decoded": 1.0, "started": 1.0}], "'computed' must be float"),
    ([{"vehicle": "1", "arrived": 1.0, "decoded": 1.0, "started": 1.0, "computed": 2.0}],
     "'vehicle' must be int"),
])
def test_a_malformed_trace_is_refused_with_the_reason(trace: object, reason: str) -> None:
    room = (StageTrace(1, 1.5, 2.5, 3.5, 4.5),) * 3  # a header the bad trace fits into
    data = encode_tensors(TensorFrame("t", 0, "c", {"x": torch.ones(2)}, room))
    (header_len,) = struct.unpack_from("<I", data, 8)
    header = json.loads(data[12 : 12 + header_len])
    header["trace"] = trace
    new = json.dumps(header).encode().ljust(header_len)
    assert len(new) == header_len
    with pytest.raises(CodecError, match=reason):
        decode_tensors(data[:12] + new + data[12 + header_len :])


def test_a_two_stage_result_carries_both_stages_in_order_with_their_compute_times() -> None:
    yolo = build_model("yolov5s", 64, seed=0)
    session = open_session(peer_config(free_tcp_endpoint()))
    nodes = [ComputeNode(session, RUN, v, {"yolov5s": yolo}) for v in (1, 2)]
    got: queue.Queue[TensorFrame] = queue.Queue()
    sub = declare_subscriber(session, keys.result(RUN, 0),
                             lambda s: got.put(decode_tensors(s.payload.to_bytes())))
    try:
        msg = AssignmentMsg.of(Assignment((2, 1), (8, 25)), run=RUN, task="t", model="yolov5s",
                               deadline_s=5.0, issued_at=0.0, policy_version=0)
        before = time.time()
        Submitter(session).submit(msg, yolo.initial_state(torch.rand(1, 3, 64, 64)))
        frame = got.get(timeout=10)
        after = time.time()
    finally:
        sub.undeclare()
        for node in nodes:
            node.close()
        session.close()
    assert [t.vehicle for t in frame.trace] == [2, 1]
    first, second = frame.trace
    assert before <= first.arrived <= first.decoded <= first.started <= first.computed
    assert first.computed <= second.arrived <= second.decoded <= second.started
    assert second.started <= second.computed <= after
    assert [t.compute_s for t in frame.trace] == [nodes[1].records[0].compute_wall_s,
                                                  nodes[0].records[0].compute_wall_s]
