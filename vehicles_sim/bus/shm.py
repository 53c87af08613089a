"""Tensor frames written into zenoh shared memory, for peers on the same host.

Python cannot hand zenoh a tensor's memory: `ZBytes` takes only bytes, bytearray, str or
a shared-memory buffer, and a shared-memory chunk offers no writable view. So the frame is
joined into `bytes` (one copy) and written into a chunk (a second), which then crosses to
the other process as a reference instead of through the socket. Peers on other hosts get
the bytes over TCP; zenoh does that fallback itself.
"""

from __future__ import annotations

import zenoh
from zenoh import shm

from vehicles_sim.bus.codec import TensorFrame, encode_tensors
from vehicles_sim.bus.config import ShmSettings


class ShmTensorEncoder:
    """Encodes frames into shared memory; plain bytes when small or when the pool is full.

    A full pool means receivers still hold earlier chunks; the frame then goes as a copy
    rather than waiting, since a stalled receiver must not stall the sender.
    """

    def __init__(self, settings: ShmSettings | None = None):
        self._settings = settings or ShmSettings()
        self._provider = (shm.ShmProvider.default_backend(self._settings.pool_bytes)
                          if self._settings.enabled else None)
        self.fallbacks = 0
        """Frames above the threshold that went as plain bytes because the pool was full."""

    def encode(self, frame: TensorFrame) -> zenoh.ZBytes:
        buf = encode_tensors(frame)
        if self._provider is None or len(buf) < self._settings.threshold_bytes:
            return zenoh.ZBytes(buf)
        try:
            chunk = self._provider.alloc(len(buf), shm.GarbageCollect())
        except zenoh.ZError:
            self.fallbacks += 1
            return zenoh.ZBytes(buf)
        chunk[0 : len(buf)] = buf
        return zenoh.ZBytes(chunk)
