"""Run a swarm in the foreground until SIGINT/SIGTERM, and parse the runners' options.

Shared by `swarmctl sim` (N vehicles in one process) and `python -m vehicles_sim` (one
vehicle per OS process); both turn the ValueErrors here into their own error messages.
"""

from __future__ import annotations

import asyncio
import signal
from collections.abc import Callable, Iterable
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicles_sim.params import SPECS_BY_NAME
from vehicles_sim.signing import load_signing_key
from vehicles_sim.swarm import DEFAULT_HOME, Swarm, SwarmConfig


def parse_home(text: str) -> tuple[float, float, float]:
    """'LAT,LON' or 'LAT,LON,ALT' (degrees, metres AMSL) -> (lat, lon, alt)."""
    try:
        values = [float(part) for part in text.split(",")]
    except ValueError:
        raise ValueError(f"--home wants LAT,LON[,ALT] in degrees, got '{text}'") from None
    if len(values) not in (2, 3):
        raise ValueError(f"--home wants LAT,LON[,ALT] in degrees, got '{text}'")
    lat, lon = values[0], values[1]
    alt = values[2] if len(values) == 3 else DEFAULT_HOME[2]
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError(f"--home latitude/longitude out of range: '{text}'")
    return lat, lon, alt


def parse_params(pairs: Iterable[str]) -> dict[str, float]:
    """['RTL_ALT=3000', ...] -> {'RTL_ALT': 3000.0}, checking names and ranges."""
    params: dict[str, float] = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        spec = SPECS_BY_NAME.get(name.strip().upper())
        if not sep or spec is None:
            known = ", ".join(SPECS_BY_NAME)
            raise ValueError(f"--param wants NAME=VALUE with NAME one of {known}; got '{pair}'")
        try:
            number = float(value)
        except ValueError:
            raise ValueError(f"--param {spec.name}: '{value}' is not a number") from None
        if not spec.low <= number <= spec.high:
            raise ValueError(f"--param {spec.name}={number:g} is outside "
                             f"[{spec.low:g}, {spec.high:g}] ({spec.doc})")
        params[spec.name] = number
    return params


def swarm_config(*, vehicles: int, speedup: float, home: str | None, spacing: float,
                 offboard_port: int, gcs_port: int, listen_port: int, position_rate_hz: float,
                 params: Iterable[str], first_index: int = 0,
                 signing_key: Path | None = None,
                 params_dir: Path | None = None) -> SwarmConfig:
    """The runners' options (0 = off for the two send ports) as a SwarmConfig; ValueError
    names the option that is wrong."""
    return SwarmConfig(
        vehicles=vehicles, first_index=first_index, speedup=speedup,
        home=parse_home(home) if home else DEFAULT_HOME, spacing_m=spacing,
        offboard_base_port=offboard_port or None, gcs_port=gcs_port or None,
        listen_base_port=listen_port, params=parse_params(params),
        rates_hz=position_rate(position_rate_hz),
        signing_key=load_signing_key(signing_key) if signing_key else None,
        params_dir=params_dir)


def position_rate(rate_hz: float) -> dict[int, float]:
    """The telemetry override for GLOBAL_POSITION_INT at `rate_hz`."""
    if not 0.0 < rate_hz <= 50.0:
        raise ValueError(f"--position-rate must be in (0, 50] Hz, got {rate_hz:g}")
    return {mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: rate_hz}


def run_until_signal(swarm: Swarm, on_ready: Callable[[], None]) -> None:
    """Serve `swarm` on a fresh loop until SIGINT or SIGTERM, then close every socket."""

    async def main() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        await swarm.serve(stop, on_ready)

    asyncio.run(main())
