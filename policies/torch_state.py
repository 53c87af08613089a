"""torch's process-wide settings, set for a block of code and put back after it.

Thread count, deterministic algorithms, default dtype and the global RNG belong to the
whole process. A command run in-process (the CLI's tests, `swarmctl bench policy` training
then timing) must leave them as it found them, or the next computation in the same process
runs on other kernels and other random numbers than it would alone.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import torch

__all__ = ["TorchState", "torch_settings"]


@dataclass(frozen=True)
class TorchState:
    """What `torch_settings` restores. The interop thread count is recorded but can only be
    set once per process, before any parallel work, so nothing here changes it."""

    threads: int
    interop_threads: int
    deterministic: bool
    deterministic_warn_only: bool
    default_dtype: torch.dtype
    rng: torch.Tensor

    @classmethod
    def capture(cls) -> TorchState:
        return cls(threads=torch.get_num_threads(),
                   interop_threads=torch.get_num_interop_threads(),
                   deterministic=torch.are_deterministic_algorithms_enabled(),
                   deterministic_warn_only=torch.is_deterministic_algorithms_warn_only_enabled(),
                   default_dtype=torch.get_default_dtype(),
                   rng=torch.get_rng_state())

    def restore(self) -> None:
        torch.set_num_threads(self.threads)
        torch.use_deterministic_algorithms(self.deterministic,
                                           warn_only=self.deterministic_warn_only)
        torch.set_default_dtype(self.default_dtype)
        torch.set_rng_state(self.rng)

    def settings_changed(self, other: TorchState) -> list[str]:
        """The settings (not the RNG, which any seeded computation advances) that differ."""
        return [f"{name}: {getattr(self, name)} -> {getattr(other, name)}"
                for name in ("threads", "interop_threads", "deterministic",
                             "deterministic_warn_only", "default_dtype")
                if getattr(self, name) != getattr(other, name)]


@contextmanager
def torch_settings(*, threads: int | None = None, deterministic: bool | None = None,
                   seed: int | None = None) -> Iterator[None]:
    """Run a block with these settings (None: leave as is); everything `TorchState` holds
    is restored on the way out, whether the block returns or raises."""
    saved = TorchState.capture()
    try:
        if threads is not None and threads > 0:
            torch.set_num_threads(threads)
        if deterministic is not None:
            torch.use_deterministic_algorithms(deterministic)
        if seed is not None:
            torch.manual_seed(seed)
        yield
    finally:
        saved.restore()
