"""Types of the compiled kernel `stage_kernel.pyx` (the checker cannot read Cython)."""

import numpy as np

from policies.env.decision import DecisionState

class StageModel:
    """One decision's inputs to the stage equations, as contiguous arrays."""

    def __init__(self, state: DecisionState) -> None: ...
    def step_terms(self, holder: int, start: int) -> tuple[np.ndarray, np.ndarray]: ...
    def lookahead(self, constants: np.ndarray, value_scale: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...
