"""The leader's side of a task on the bus: its assignment, then its input tensor.

The vehicles' side (the compute node that runs each stage and sends the cut on) is
`vehicles_sim.compute.compute_node`; the DNN stage (`stage.DnnStage`) submits through
this.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
import zenoh

from vehicles_sim.bus import keys
from vehicles_sim.bus.assignment import AssignmentMsg, encode_assignment
from vehicles_sim.bus.codec import TensorFrame
from vehicles_sim.bus.keys import Kind
from vehicles_sim.bus.session import declare_publisher
from vehicles_sim.bus.shm import ShmTensorEncoder


class Submitter:
    """The leader's side: the assignment to every UAV of the pipeline, then the input cut.

    The input goes through shared memory as the cuts do: put as plain `bytes`, a frame
    costs a third copy (`ZBytes` copies its bytes, then zenoh copies them into its own
    pool).
    """

    def __init__(self, session: zenoh.Session):
        self._session = session
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._encoder = ShmTensorEncoder()

    def _put(self, key: str, kind: Kind, payload: object) -> None:
        if key not in self._publishers:
            self._publishers[key] = declare_publisher(self._session, key, kind)
        self._publishers[key].put(payload)

    def submit(self, msg: AssignmentMsg, state: Mapping[str, torch.Tensor]) -> None:
        payload = encode_assignment(msg)
        for uav in msg.uavs:
            self._put(keys.assign(msg.run, uav), Kind.ASSIGN, payload)
        self._put(keys.tensor(msg.run, msg.uavs[0]), Kind.TENSOR,
                  self._encoder.encode(TensorFrame(msg.task, 0, "0", state)))
