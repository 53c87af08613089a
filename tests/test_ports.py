"""Free-port helpers: the block is consecutive and really free, and a taken port is skipped."""

from __future__ import annotations

import socket

from vehicles_sim.ports import free_port, free_udp_port_block


def test_block_is_consecutive_and_bindable() -> None:
    base = free_udp_port_block(5)
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(5)]
    try:
        for i, sock in enumerate(socks):
            sock.bind(("127.0.0.1", base + i))
    finally:
        for sock in socks:
            sock.close()


def test_a_held_port_is_never_handed_out() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as held:
        held.bind(("127.0.0.1", 0))
        taken = held.getsockname()[1]
        assert all(free_port(socket.SOCK_STREAM) != taken for _ in range(50))
