"""Mission files the CLI and view tests write: small enough to fly in seconds."""

from __future__ import annotations


def two_vehicles(name: str) -> str:
    """Two vehicles in line, two targets 300 m apart (a short flight at speed-up 200)."""
    return f"""\
name: {name}
origin: {{lat: 47.397742, lon: 8.545594}}
altitude_m: 20
speed_mps: 20
swarm: {{vehicles: 2, formation: line, spacing_m: 10}}
targets:
  - {{id: A, east_m: 300.0, north_m: 0.0, task_gb: 2.0}}
  - {{id: B, east_m: 300.0, north_m: 300.0, task_gb: 1.0}}
"""
