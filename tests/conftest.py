"""Shared test helpers: free loopback ports (tests never hard-code a port)."""

from __future__ import annotations

import socket

import pytest

from vehicles_sim.ports import free_port, free_udp_port_block

__all__ = ["free_tcp_port", "free_udp_port", "free_udp_port_block"]


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago."""
    return free_port(socket.SOCK_DGRAM)


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    return free_port(socket.SOCK_STREAM)


@pytest.fixture
def udp_port() -> int:
    return free_udp_port()
