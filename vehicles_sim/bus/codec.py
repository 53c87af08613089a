"""Tensor frames on the bus: a small JSON header plus the tensors' raw bytes. No pickle.

Layout of one frame (little endian):

    magic "SWTF" | version u8 | flags u8 (0) | reserved u16 (0) | header length u32
    header: UTF-8 JSON {"task", "stage", "cut", "tensors": [{"name", "dtype", "shape",
            "offset", "nbytes"}, ...], optional "trace": [{"vehicle", "arrived", "decoded",
            "started", "computed"}, ...]}
    tensor data, each tensor starting at a 64-byte aligned offset from the frame start

A frame holds a dict of named tensors because some cuts (YOLOv5s' skip connections) pass
several tensors to the next stage. The trace holds one entry per pipeline stage that ran
before the frame was sent, so the result tells the leader what each stage's compute took and
where the time between stages went. Decoding returns read-only views on the received bytes
(`torch.frombuffer`, no copy): clone a tensor before writing into it.
"""

from __future__ import annotations

import json
import struct
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch

MAGIC = b"SWTF"
VERSION = 1
ALIGN = 64
_PREFIX = struct.Struct("<4sBBHI")
_MAX_HEADER = 1 << 20
_MAX_DIMS = 8

DTYPES: dict[str, torch.dtype] = {
    "float32": torch.float32,
    "float16": torch.float16,
    "bfloat16": torch.bfloat16,
    "float64": torch.float64,
    "int64": torch.int64,
    "int32": torch.int32,
    "int16": torch.int16,
    "int8": torch.int8,
    "uint8": torch.uint8,
    "bool": torch.bool,
}
_DTYPE_NAMES = {dtype: name for name, dtype in DTYPES.items()}

# torch warns that a tensor on immutable bytes is not writable; the module docstring says so.
warnings.filterwarnings("ignore", message="The given buffer is not writable", module=__name__)


class CodecError(ValueError):
    """A bus message that cannot be decoded (wrong magic, version, header or sizes)."""


@dataclass(frozen=True)
class StageTrace:
    """Wall-clock instants (`time.time()`, s) of one stage on its vehicle.

    Comparable across processes on one host only. arrived: the frame's callback began;
    decoded: `to_bytes` and decode done; started/computed: around the model's blocks.
    """

    vehicle: int
    arrived: float
    decoded: float
    started: float
    computed: float

    @property
    def compute_s(self) -> float:
        return self.computed - self.started


_TRACE_FIELDS = ("arrived", "decoded", "started", "computed")


@dataclass(frozen=True)
class TensorFrame:
    """The tensors crossing one cut of task `task` after pipeline stage `stage`."""

    task: str
    stage: int
    cut: str
    tensors: Mapping[str, torch.Tensor]
    trace: tuple[StageTrace, ...] = ()
    """The stages that ran before this cut, in pipeline order."""


def _align(n: int) -> int:
    return (n + ALIGN - 1) // ALIGN * ALIGN


def _layout(frame: TensorFrame) -> tuple[bytes, list[tuple[torch.Tensor, int, int]]]:
    """The header bytes and each tensor with its offset and size."""
    if not frame.tensors:
        raise CodecError("a tensor frame needs at least one tensor")
    specs, placed = [], []
    for name, tensor in frame.tensors.items():
        if tensor.dtype not in _DTYPE_NAMES:
            raise CodecError(f"tensor {name!r} has unsupported dtype {tensor.dtype}")
        nbytes = tensor.numel() * tensor.element_size()
        specs.append({"name": name, "dtype": _DTYPE_NAMES[tensor.dtype],
                      "shape": list(tensor.shape), "nbytes": nbytes})
        placed.append((tensor, nbytes))
    # Offsets depend on the header's length, which depends on the offsets' digits: the data
    # starts after the header as it would be with 13-digit offsets, an upper bound.
    draft: dict[str, Any] = {"task": frame.task, "stage": frame.stage, "cut": frame.cut,
                             "tensors": specs}
    if frame.trace:
        draft["trace"] = [{"vehicle": t.vehicle} | {f: getattr(t, f) for f in _TRACE_FIELDS}
                          for t in frame.trace]
    for spec in specs:
        spec["offset"] = 1 << 40
    data_start = _align(_PREFIX.size + len(json.dumps(draft, separators=(",", ":"))))
    offset, out = data_start, []
    for spec, (tensor, nbytes) in zip(specs, placed, strict=True):
        spec["offset"] = offset
        out.append((tensor, offset, nbytes))
        offset = _align(offset + nbytes)
    return json.dumps(draft, separators=(",", ":")).encode(), out


def encode_tensors(frame: TensorFrame) -> bytes:
    """One frame as `bytes`: the tensors' memory joined behind the header in one copy.

    `bytes` rather than a reused `bytearray`: the binding reads a `bytearray` argument about
    twice as slowly (`ZBytes`, shared-memory writes; it appears to copy it first), which
    cost more than the fresh allocation (measured in-process at 1 MB: 377 us against
    711 us per frame into shared memory).
    """
    header, placed = _layout(frame)
    end = _PREFIX.size + len(header)
    pieces: list[Any] = [_PREFIX.pack(MAGIC, VERSION, 0, 0, len(header)), header]
    for tensor, offset, nbytes in placed:
        pieces.append(bytes(offset - end))
        if nbytes:
            pieces.append(tensor.detach().contiguous().reshape(-1).view(torch.uint8).numpy())
        end = offset + nbytes
    return b"".join(pieces)


def _field(header: dict[str, Any], name: str, kind: type) -> Any:
    value = header.get(name)
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise CodecError(f"tensor frame header field {name!r} must be {kind.__name__}, "
                         f"got {value!r}")
    return value


def _decode_tensor(data: bytes, spec: Any, data_start: int) -> tuple[str, torch.Tensor]:
    if not isinstance(spec, dict):
        raise CodecError(f"tensor entry must be an object, got {spec!r}")
    name = _field(spec, "name", str)
    dtype_name = _field(spec, "dtype", str)
    if dtype_name not in DTYPES:
        raise CodecError(f"tensor {name!r}: unknown dtype {dtype_name!r}")
    dtype = DTYPES[dtype_name]
    shape = _field(spec, "shape", list)
    if len(shape) > _MAX_DIMS or not all(
        isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in shape
    ):
        raise CodecError(f"tensor {name!r}: bad shape {shape!r}")
    offset, nbytes = _field(spec, "offset", int), _field(spec, "nbytes", int)
    numel = 1
    for d in shape:
        numel *= d
    if nbytes != numel * dtype.itemsize:
        raise CodecError(f"tensor {name!r}: {nbytes} bytes do not hold shape {shape} "
                         f"of {dtype_name}")
    if offset < data_start or offset % ALIGN or offset + nbytes > len(data):
        raise CodecError(f"tensor {name!r}: bytes [{offset}, {offset + nbytes}) lie outside "
                         f"the frame's data [{data_start}, {len(data)})")
    if numel == 0:
        return name, torch.empty(shape, dtype=dtype)
    flat = torch.frombuffer(data, dtype=dtype, count=numel, offset=offset)
    return name, flat.view(shape)


def _decode_trace(header: dict[str, Any]) -> tuple[StageTrace, ...]:
    entries = header.get("trace", [])
    if not isinstance(entries, list):
        raise CodecError(f"tensor frame trace must be a list, got {entries!r}")
    trace = []
    for entry in entries:
        if not isinstance(entry, dict):
            raise CodecError(f"trace entry must be an object, got {entry!r}")
        times = [_field(entry, f, float) for f in _TRACE_FIELDS]
        trace.append(StageTrace(_field(entry, "vehicle", int), *times))
    return tuple(trace)


def decode_tensors(data: bytes) -> TensorFrame:
    """Parse and validate a frame; tensors are read-only views on `data` (no copy)."""
    if len(data) < _PREFIX.size:
        raise CodecError(f"tensor frame of {len(data)} bytes is shorter than its prefix")
    magic, version, flags, _, header_len = _PREFIX.unpack_from(data)
    if magic != MAGIC:
        raise CodecError(f"not a tensor frame (magic {magic!r}, expected {MAGIC!r})")
    if version != VERSION:
        raise CodecError(f"tensor frame version {version}, this build reads {VERSION}")
    if flags:
        raise CodecError(f"tensor frame flags {flags:#x} are not understood")
    if header_len > _MAX_HEADER or _PREFIX.size + header_len > len(data):
        raise CodecError(f"tensor frame header of {header_len} bytes overruns the frame")
    try:
        header = json.loads(bytes(data[_PREFIX.size : _PREFIX.size + header_len]))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CodecError(f"tensor frame header is not JSON: {exc}") from None
    if not isinstance(header, dict):
        raise CodecError("tensor frame header must be a JSON object")
    specs = _field(header, "tensors", list)
    if not specs:
        raise CodecError("tensor frame holds no tensors")
    data_start = _align(_PREFIX.size + header_len)
    tensors = dict(_decode_tensor(data, spec, data_start) for spec in specs)
    if len(tensors) != len(specs):
        raise CodecError("tensor frame repeats a tensor name")
    return TensorFrame(task=_field(header, "task", str), stage=_field(header, "stage", int),
                       cut=_field(header, "cut", str), tensors=tensors,
                       trace=_decode_trace(header))
