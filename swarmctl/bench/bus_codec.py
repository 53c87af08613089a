"""Codec throughput and latency between two OS processes: TCP, raw zenoh, our tensor codec.

The sender (the calling process) spawns a receiver with `python -m swarmctl.bench.bus_codec`.
The receiver turns every message into Python-owned data, as a compute node must (raw zenoh:
`to_bytes()`; codec: `to_bytes()` then `decode_tensors`; TCP: `recv_into` a buffer), and
answers each with a tiny ack. Throughput keeps `WINDOW` messages in flight; latency is the
round trip of one payload and its ack.
"""

from __future__ import annotations

import os
import socket
import statistics
import struct
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, TypeAlias

from vehicles_sim.bus.config import free_tcp_endpoint, peer_config

if TYPE_CHECKING:
    import zenoh
    import zenoh.handlers

WINDOW = 4
DATA_KEY = "bench/bus/data"
ACK_KEY = "bench/bus/ack"
_LEN = struct.Struct("<Q")
_READY_TIMEOUT_S = 20.0
LABELS = {
    "raw": "zenoh bytes",
    "tobytes": "zenoh tensor.tobytes()",
    "codec": "zenoh our codec+SHM",
}
"""Encodings the zenoh rows compare: the floor (bytes ready before the clock starts), what a
tensor costs without our codec, and our codec."""


@dataclass(frozen=True)
class CodecRow:
    """One measured cell: a transport (and encoding) at one payload size."""

    transport: str
    payload_bytes: int
    messages: int
    throughput_mb_s: float
    latency_p50_ms: float


def _messages_for(size: int, total_bytes: int) -> int:
    return max(16, min(2000, total_bytes // size))


def _row(transport: str, size: int, n: int, elapsed: float, rtts: list[float]) -> CodecRow:
    return CodecRow(transport, size, n, n * size / elapsed / 1e6,
                    statistics.median(rtts) * 1e3)


def _spawn(*args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "swarmctl.bench.bus_codec", *args])


def _stop(proc: subprocess.Popen[bytes]) -> None:
    proc.terminate()
    try:
        proc.wait(5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _windowed(send: Callable[[], None], wait_ack: Callable[[], None], n: int) -> float:
    start = time.perf_counter()
    for i in range(n):
        if i >= WINDOW:
            wait_ack()
        send()
    for _ in range(min(WINDOW, n)):
        wait_ack()
    return time.perf_counter() - start


def _round_trips(send: Callable[[], None], wait_ack: Callable[[], None], n: int) -> list[float]:
    rtts = []
    for _ in range(n):
        start = time.perf_counter()
        send()
        wait_ack()
        rtts.append(time.perf_counter() - start)
    return rtts


def measure_tcp(sizes: list[int], rounds: int, round_bytes: int, pings: int) -> list[CodecRow]:
    """A plain TCP socket on loopback, length-prefixed frames: the reference."""
    rows = []
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as server:
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        server.settimeout(_READY_TIMEOUT_S)
        proc = _spawn("tcp", str(server.getsockname()[1]), str(max(sizes)))
        try:
            conn, _ = server.accept()
            with conn:
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                for size in sizes:
                    payload = _payload(size)
                    prefix = _LEN.pack(size)

                    def send(payload: bytes = payload, prefix: bytes = prefix) -> None:
                        conn.sendall(prefix)
                        conn.sendall(payload)

                    def wait_ack() -> None:
                        if not conn.recv(1):
                            raise ConnectionError("TCP bench receiver closed the connection")

                    n = _messages_for(size, round_bytes)
                    elapsed = [_windowed(send, wait_ack, n) for _ in range(rounds)]
                    rows.append(_row("TCP socket", size, n, statistics.median(elapsed),
                                     _round_trips(send, wait_ack, pings)))
        finally:
            _stop(proc)
    return rows


def measure_zenoh(sizes: list[int], rounds: int, round_bytes: int, pings: int) -> list[CodecRow]:
    """zenoh peers on loopback, one row per entry of `LABELS`.

    The encodings' rounds alternate against one receiver, so a load spike from other
    processes on the machine hits both alike; each row reports the median round.
    """
    from vehicles_sim.bus.keys import Kind
    from vehicles_sim.bus.session import open_session, qos_options

    listen, peer = free_tcp_endpoint(), free_tcp_endpoint()
    session = open_session(peer_config(listen))
    proc = _spawn("zenoh", peer, listen)
    rows = []
    try:
        pubs = {enc: session.declare_publisher(f"{DATA_KEY}/{enc}", **qos_options(Kind.TENSOR))
                for enc in LABELS}
        acks = session.declare_subscriber(ACK_KEY)
        _await_receiver(pubs["raw"], acks)

        def wait_ack() -> None:
            acks.recv()

        for size in sizes:
            n = _messages_for(size, round_bytes)
            sends = {enc: _sender(pubs[enc], _payload_maker(enc, size)) for enc in pubs}
            elapsed: dict[str, list[float]] = {enc: [] for enc in pubs}
            for _ in range(rounds):
                for enc, send in sends.items():
                    elapsed[enc].append(_windowed(send, wait_ack, n))
            for enc, label in LABELS.items():
                rows.append(_row(label, size, n, statistics.median(elapsed[enc]),
                                 _round_trips(sends[enc], wait_ack, pings)))
        for pub in pubs.values():
            pub.undeclare()
        acks.undeclare()
    finally:
        _stop(proc)
        session.close()
    return rows


Payload: TypeAlias = "bytes | zenoh.ZBytes"


def _sender(pub: zenoh.Publisher, make: Callable[[], Payload]) -> Callable[[], None]:
    return lambda: pub.put(make())


def _await_receiver(pub: zenoh.Publisher,
                    acks: zenoh.Subscriber[zenoh.handlers.Handler[zenoh.Sample]]) -> None:
    """Ping until the receiver answers, then drain the extra acks."""
    deadline = time.monotonic() + _READY_TIMEOUT_S
    while acks.try_recv() is None:
        if time.monotonic() > deadline:
            raise TimeoutError("zenoh bench receiver did not answer")
        pub.put(b"hello")
        time.sleep(0.05)
    time.sleep(0.2)
    while acks.try_recv() is not None:
        pass


def _payload(size: int) -> bytes:
    """Real bytes: `bytes(size)` would be the kernel's shared zero page, cheaper to read
    than any tensor (it made raw sends look twice as fast)."""
    return os.urandom(size)


def _payload_maker(encoding: str, size: int) -> Callable[[], Payload]:
    if encoding == "raw":
        payload = _payload(size)
        return lambda: payload
    import torch

    tensor = torch.frombuffer(bytearray(_payload(size)), dtype=torch.float32)
    if encoding == "tobytes":
        return lambda: tensor.numpy().tobytes()

    from vehicles_sim.bus.codec import TensorFrame
    from vehicles_sim.bus.shm import ShmTensorEncoder

    encoder = ShmTensorEncoder()
    frame = TensorFrame("bench", 0, "cut", {"x": tensor})
    return lambda: encoder.encode(frame)


def measure_codec(
    sizes: list[int], rounds: int = 5, round_bytes: int = 64 << 20, pings: int = 30
) -> list[CodecRow]:
    """All three transports in one run, between this process and a spawned receiver."""
    return (measure_tcp(sizes, rounds, round_bytes, pings)
            + measure_zenoh(sizes, rounds, round_bytes, pings))


def rows_as_dicts(rows: list[CodecRow]) -> list[dict[str, Any]]:
    return [asdict(r) for r in rows]


def _receive_tcp(port: int, max_size: int) -> None:
    buf = bytearray(max_size)
    view = memoryview(buf)
    with socket.create_connection(("127.0.0.1", port)) as conn:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        while True:
            if conn.recv_into(view[: _LEN.size], _LEN.size, socket.MSG_WAITALL) < _LEN.size:
                return
            (size,) = _LEN.unpack_from(buf)
            got = 0
            while got < size:
                n = conn.recv_into(view[got:size], size - got)
                if not n:
                    return
                got += n
            conn.sendall(b"k")


def _receive_zenoh(listen: str, connect: str) -> None:
    from vehicles_sim.bus.codec import decode_tensors
    from vehicles_sim.bus.session import open_session

    session = open_session(peer_config(listen, [connect]))
    ack = session.declare_publisher(ACK_KEY)
    data = session.declare_subscriber(f"{DATA_KEY}/*")
    while True:
        sample = data.recv()
        payload = sample.payload.to_bytes()
        if str(sample.key_expr).endswith("/codec"):
            decode_tensors(payload)
        ack.put(b"k")


def main(argv: list[str]) -> None:
    """Receiver entry: `tcp PORT MAX_SIZE` or `zenoh LISTEN CONNECT`."""
    if argv[0] == "tcp":
        _receive_tcp(int(argv[1]), int(argv[2]))
    else:
        _receive_zenoh(argv[1], argv[2])


if __name__ == "__main__":
    main(sys.argv[1:])
