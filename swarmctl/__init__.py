"""swarmctl: plan, fly and run split DNN inference on a MAVLink UAV swarm."""

__version__ = "0.1.0"
