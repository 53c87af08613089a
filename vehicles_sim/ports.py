"""Free loopback ports, found by asking the kernel: nothing we start hard-codes a port that
another run (or another test) may hold."""

from __future__ import annotations

import socket

LOOPBACK = "127.0.0.1"


def free_port(kind: int = socket.SOCK_DGRAM, host: str = LOOPBACK) -> int:
    """A port (UDP by default, `socket.SOCK_STREAM` for TCP) that was free a moment ago."""
    with socket.socket(socket.AF_INET, kind) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def free_udp_port_block(count: int, host: str = LOOPBACK, attempts: int = 200) -> int:
    """The first of `count` consecutive UDP ports that were free a moment ago.

    The vehicles number their ports base + i, so the block must be consecutive; it is
    probed from the kernel's ephemeral picks, which other programs avoid reusing.
    Raises OSError when no block is found.
    """
    for _ in range(attempts):
        base = free_port(socket.SOCK_DGRAM, host)
        if base + count > 65535:
            continue
        socks = []
        try:
            for port in range(base, base + count):
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(sock)
                sock.bind((host, port))
            return base
        except OSError:
            continue
        finally:
            for sock in socks:
                sock.close()
    raise OSError(f"no {count} consecutive free UDP ports on {host}")
