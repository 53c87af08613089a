"""The onboard compute node: runs layer slices of the task models, talks zenoh."""
