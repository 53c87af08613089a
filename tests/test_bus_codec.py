"""Tensor frames and assignment messages: round trips and rejected input (no sockets)."""

from __future__ import annotations

import json
import struct

import pytest
import torch

from policies.env.assignment import Assignment
from vehicles_sim.bus.assignment import (
    AssignmentError,
    AssignmentMsg,
    decode_assignment,
    encode_assignment,
)
from vehicles_sim.bus.codec import (
    ALIGN,
    DTYPES,
    CodecError,
    TensorFrame,
    decode_tensors,
    encode_tensors,
)

pytestmark = pytest.mark.filterwarnings("ignore:The given buffer is not writable")


def _sample(dtype: torch.dtype, shape: tuple[int, ...]) -> torch.Tensor:
    g = torch.Generator().manual_seed(7)
    if dtype == torch.bool:
        return torch.rand(shape, generator=g) > 0.5
    if dtype.is_floating_point:
        return torch.randn(shape, generator=g).to(dtype)
    return torch.randint(-100 if dtype != torch.uint8 else 0, 100, shape, generator=g, dtype=dtype)


@pytest.mark.parametrize("dtype", list(DTYPES.values()), ids=list(DTYPES))
@pytest.mark.parametrize("shape", [(), (5,), (1, 3, 7, 5), (2, 0, 4)], ids=str)
def test_tensor_round_trip_is_bit_identical(dtype: torch.dtype, shape: tuple[int, ...]) -> None:
    x = _sample(dtype, shape)
    got = decode_tensors(encode_tensors(TensorFrame("q2-t5", 3, "cut9", {"x": x})))
    assert (got.task, got.stage, got.cut) == ("q2-t5", 3, "cut9")
    y = got.tensors["x"]
    assert y.dtype == dtype and y.shape == x.shape
    assert y.reshape(-1).view(torch.uint8).tolist() == x.reshape(-1).view(torch.uint8).tolist()


def test_multi_tensor_cut_keeps_names_order_and_alignment() -> None:
    # A YOLOv5s cut carries the trunk and the skip connections the head needs later.
    tensors = {
        "p5": torch.randn(1, 256, 20, 20),
        "p4": torch.randn(1, 128, 40, 40),
        "p3": torch.randn(1, 64, 80, 80).half(),
        "idx": torch.arange(3),
    }
    data = encode_tensors(TensorFrame("t", 1, "after-9", tensors))
    (header_len,) = struct.unpack_from("<I", data, 8)
    specs = json.loads(data[12 : 12 + header_len])["tensors"]
    assert [s["name"] for s in specs] == ["p5", "p4", "p3", "idx"]
    assert all(s["offset"] % ALIGN == 0 for s in specs)
    got = decode_tensors(data).tensors
    assert list(got) == list(tensors)
    assert all(torch.equal(got[k], v) for k, v in tensors.items())


def test_non_contiguous_input_is_sent_in_logical_order() -> None:
    x = torch.arange(12.0).reshape(3, 4).t()
    y = decode_tensors(encode_tensors(TensorFrame("t", 0, "c", {"x": x}))).tensors["x"]
    assert y.tolist() == [[0.0, 4.0, 8.0], [1.0, 5.0, 9.0], [2.0, 6.0, 10.0], [3.0, 7.0, 11.0]]


def test_decoded_tensors_are_views_on_the_payload() -> None:
    data = bytearray(encode_tensors(TensorFrame("t", 0, "c", {"x": torch.zeros(4)})))
    y = decode_tensors(data).tensors["x"]
    offset = len(data) - 16
    data[offset : offset + 4] = struct.pack("<f", 2.5)
    assert y[0].item() == 2.5


def _frame_bytes() -> bytearray:
    return bytearray(encode_tensors(TensorFrame("t", 0, "c", {"x": torch.ones(2, 3)})))


def _with_header(change: dict) -> bytes:
    data = _frame_bytes()
    (header_len,) = struct.unpack_from("<I", data, 8)
    header = json.loads(data[12 : 12 + header_len])
    header["tensors"][0].update(change.get("tensor", {}))
    header.update(change.get("frame", {}))
    new = json.dumps(header).encode()
    body = data[12 + header_len :]
    return struct.pack("<4sBBHI", b"SWTF", 1, 0, 0, len(new)) + new + body


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"SWT", "shorter than its prefix"),
        (b"XXXX" + bytes(_frame_bytes()[4:]), "not a tensor frame"),
        (bytes(_frame_bytes()[:4]) + b"\x02" + bytes(_frame_bytes()[5:]), "version 2"),
        (bytes(_frame_bytes()[:5]) + b"\x01" + bytes(_frame_bytes()[6:]), "flags"),
        (struct.pack("<4sBBHI", b"SWTF", 1, 0, 0, 5000) + b"{}", "overruns"),
        (struct.pack("<4sBBHI", b"SWTF", 1, 0, 0, 3) + b"{x}", "not JSON"),
        (struct.pack("<4sBBHI", b"SWTF", 1, 0, 0, 2) + b"[]", "JSON object"),
        (bytes(_frame_bytes()[:-1]), "outside the frame"),
        (_with_header({"tensor": {"dtype": "complex64"}}), "unknown dtype"),
        (_with_header({"tensor": {"shape": [2, 2]}}), "do not hold shape"),
        (_with_header({"tensor": {"shape": [-2, -3]}}), "bad shape"),
        (_with_header({"tensor": {"offset": 8}}), "outside the frame"),
        (_with_header({"tensor": {"offset": 65}}), "outside the frame"),
        (_with_header({"frame": {"tensors": []}}), "holds no tensors"),
        (_with_header({"frame": {"stage": "1"}}), "'stage' must be int"),
        (_with_header({"frame": {"stage": True}}), "'stage' must be int"),
        (_with_header({"frame": {"task": None}}), "'task' must be str"),
    ],
)
def test_malformed_frames_raise_codec_error(data: bytes, message: str) -> None:
    with pytest.raises(CodecError, match=message):
        decode_tensors(data)


def test_repeated_tensor_name_is_rejected() -> None:
    frame = TensorFrame("t", 0, "c", {"x": torch.ones(2), "y": torch.zeros(2)})
    forged = encode_tensors(frame).replace(b'"name":"y"', b'"name":"x"')
    with pytest.raises(CodecError, match="repeats a tensor name"):
        decode_tensors(forged)


def test_unsupported_dtype_and_empty_frame_are_refused_on_encode() -> None:
    with pytest.raises(CodecError, match="unsupported dtype"):
        encode_tensors(TensorFrame("t", 0, "c", {"z": torch.zeros(2, dtype=torch.complex64)}))
    with pytest.raises(CodecError, match="at least one tensor"):
        encode_tensors(TensorFrame("t", 0, "c", {}))


def _assignment() -> AssignmentMsg:
    return AssignmentMsg.of(
        Assignment((0, 3, 1), (4, 9, 24)),
        run="demo",
        task="q1-0",
        model="yolov5s",
        deadline_s=2.0,
        issued_at=1700000000.25,
        policy_version=3,
    )


def test_assignment_round_trip_and_pipeline_helpers() -> None:
    msg = _assignment()
    got = decode_assignment(encode_assignment(msg))
    assert got == msg
    assert got.decision == Assignment((0, 3, 1), (4, 9, 24))
    assert [got.blocks_of(u) for u in (0, 3, 1)] == [(0, 4), (4, 9), (9, 24)]
    assert [got.next_hop(u) for u in (0, 3, 1)] == [3, 1, None]
    with pytest.raises(KeyError, match="UAV 2 has no stage"):
        got.stage_of(2)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(v=2), "version 2"),
        (lambda d: d.pop("v"), "version None"),
        (lambda d: d.update(split_points=[4, 24, 9]), "stage ends must increase"),
        (lambda d: d.update(uavs=[3, 0, 1]), "leader holds the data"),
        (lambda d: d.update(uavs=[0, 3]), "one split point"),
        (lambda d: d.update(uavs=[0, -3, 1]), "negative id"),
        (lambda d: d.update(deadline_s=0), "'deadline_s'"),
        (lambda d: d.update(deadline_s="2"), "'deadline_s'"),
        (lambda d: d.update(task=""), "'task'"),
        (lambda d: d.update(extra=1), "'extra'"),
        (lambda d: d.pop("model"), "'model'"),
    ],
)
def test_bad_assignments_name_the_problem(edit, message: str) -> None:
    raw = json.loads(encode_assignment(_assignment()))
    edit(raw)
    with pytest.raises(AssignmentError, match=message):
        decode_assignment(json.dumps(raw).encode())


@pytest.mark.parametrize("data", [b"", b"\xff\xfe", b"[1, 2]", b"null"])
def test_non_object_assignments_are_rejected(data: bytes) -> None:
    with pytest.raises(AssignmentError):
        decode_assignment(data)
