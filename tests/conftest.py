"""Shared test helpers: free loopback ports (tests never hard-code a port), and a guard that
keeps every test from inheriting torch's process-wide settings from the tests before it."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest

from policies.torch_state import TorchState
from vehicles_sim.ports import free_port, free_udp_port_block

__all__ = ["free_tcp_port", "free_udp_port", "free_udp_port_block"]


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter,
                            config: pytest.Config) -> None:
    """The random order's seed, printed even under -q (pytest-randomly's own line is a
    header, which -q hides), with the command that repeats the order."""
    seed = getattr(config.option, "randomly_seed", None)
    if isinstance(seed, int):
        terminalreporter.write_line(
            f"tests ran in random order, seed {seed}: repeat it with "
            f"`.venv/bin/python -m pytest -q --randomly-seed={seed}` ("
            f"`-p no:randomly` runs them in file order)")


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago."""
    return free_port(socket.SOCK_DGRAM)


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    return free_port(socket.SOCK_STREAM)


@pytest.fixture
def udp_port() -> int:
    return free_udp_port()


@pytest.fixture(autouse=True)
def _torch_state_is_left_as_found() -> Iterator[None]:
    """Fails a test whose code leaves torch's thread count, deterministic mode or default
    dtype changed (code that sets them must restore them: `policies.torch_state`), then puts
    everything back, the global RNG included, so that no test's result depends on order."""
    before = TorchState.capture()
    yield
    changed = before.settings_changed(TorchState.capture())
    before.restore()
    if changed:
        pytest.fail("torch's process-wide settings were left changed: " + "; ".join(changed))
