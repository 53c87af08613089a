"""zenoh session configurations as plain dicts: peer on loopback, client of a router, router.

The builders return JSON-able dicts so they can be checked without opening a socket;
`to_zenoh` turns one into a `zenoh.Config`. Every builder switches multicast scouting off:
it sends to 224.0.0.224 on the real interface, and our runs must stay on loopback.
"""

from __future__ import annotations

import json
import socket
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from vehicles_sim.bus.auth import BusCredentials
from vehicles_sim.ports import free_port

if TYPE_CHECKING:  # imported where a session opens, so importing this module stays cheap
    import zenoh

Mode = Literal["peer", "client", "router"]

LOOPBACK = "127.0.0.1"
DEFAULT_ROUTER_ENDPOINT = f"tcp/{LOOPBACK}:7447"


@dataclass(frozen=True)
class ShmSettings:
    """Shared memory between processes on one host (the zenoh wheel is built with it).

    `pool_bytes` is the pool zenoh copies large `bytes` payloads into on its own
    ("transport optimization"); payloads above `threshold_bytes` use it. The default
    pool of 16 MB holds only one 8 MB tensor in flight, so we size it for several.
    """

    enabled: bool = True
    pool_bytes: int = 64 << 20
    threshold_bytes: int = 3072


def tcp_endpoint(port: int, host: str = LOOPBACK) -> str:
    """A zenoh locator, e.g. `tcp/127.0.0.1:7447`."""
    return f"tcp/{host}:{port}"


def free_tcp_endpoint(host: str = LOOPBACK) -> str:
    """A loopback endpoint on a port the OS reports free now (tests never hard-code ports)."""
    return tcp_endpoint(free_port(socket.SOCK_STREAM, host), host)


def any_port_endpoint(host: str = LOOPBACK) -> str:
    """A listen endpoint on port 0: the OS binds a free port, and zenoh's gossip tells the
    other peers which, so nobody picks a port that another process may take first."""
    return tcp_endpoint(0, host)


def check_endpoint(endpoint: str, listen: bool = False) -> str:
    """Reject anything but `tcp/HOST:PORT`, the only locator form our runs use (port 0 only
    to listen on: the OS picks)."""
    proto, sep, rest = endpoint.partition("/")
    host, colon, port = rest.rpartition(":")
    if proto != "tcp" or not sep or not colon or not host or not port.isdigit():
        raise ValueError(f"zenoh endpoint {endpoint!r} is not of the form tcp/HOST:PORT")
    low = 0 if listen else 1
    if not low <= int(port) < 65536:
        raise ValueError(f"zenoh endpoint {endpoint!r} has port {port} outside {low}..65535")
    return endpoint


def _base(mode: Mode, listen: list[str], connect: list[str], shm: ShmSettings,
          auth: BusCredentials | None = None) -> dict[str, Any]:
    config: dict[str, Any] = {
        "mode": mode,
        "listen": {"endpoints": [check_endpoint(e, listen=True) for e in listen]},
        "connect": {"endpoints": [check_endpoint(e) for e in connect]},
        "scouting": {
            "multicast": {"enabled": False},
            # Gossip over the explicit links lets peers that only know one endpoint find
            # the others, which is how a vehicle that joins late meets the whole swarm.
            "gossip": {
                "enabled": True,
                # Only the peer with the greater zid opens a gossiped link. With usrpwd auth,
                # two peers opening to each other at once sometimes both gave up, and a late
                # joiner never linked to every vehicle (docs/bus.md).
                "autoconnect_strategy": {"peer": {"to_peer": "greater-zid",
                                                  "to_router": "always"}},
            },
        },
        "transport": {
            "shared_memory": {
                "enabled": shm.enabled,
                "transport_optimization": {
                    "enabled": shm.enabled,
                    "pool_size": shm.pool_bytes,
                    "message_size_threshold": shm.threshold_bytes,
                },
            },
        },
    }
    if auth is not None:
        config["transport"]["auth"] = {"usrpwd": auth.usrpwd()}
    return config


def peer_config(
    listen: str, connect: list[str] | tuple[str, ...] = (), shm: ShmSettings | None = None,
    auth: BusCredentials | None = None,
) -> dict[str, Any]:
    """The embedded default: a peer listening on its own loopback port, linked to the others;
    with `auth`, linked only to sessions that present the same credentials."""
    return _base("peer", [listen], [e for e in connect if e != listen], shm or ShmSettings(),
                 auth)


def client_config(router: str, shm: ShmSettings | None = None,
                  auth: BusCredentials | None = None) -> dict[str, Any]:
    """A client that reaches everyone through one router (`--connect tcp/HOST:7447`)."""
    return _base("client", [], [router], shm or ShmSettings(), auth)


def router_config(listen: str = DEFAULT_ROUTER_ENDPOINT,
                  auth: BusCredentials | None = None) -> dict[str, Any]:
    """A router (the Python wheel runs as one; there is no zenohd here)."""
    return _base("router", [listen], [], ShmSettings(), auth)


def to_zenoh(config: dict[str, Any]) -> zenoh.Config:
    """Build the `zenoh.Config` (imported here so importing this module stays cheap)."""
    import zenoh

    return zenoh.Config.from_json5(json.dumps(config))
