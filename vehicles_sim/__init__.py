"""Simulated MAVLink vehicles, their onboard compute node and the zenoh bus."""
