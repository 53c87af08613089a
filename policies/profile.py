"""Per-block profiles of the DNN models: the c_{i,l}, m_{i,l} and W_{i,l} of the system model.

Profiles are measured from the real torch modules (`policies.models`) and shipped as JSON in
`policies/profiles/`, so the environment and the oracle read them without running torch.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

PROFILE_DIR = Path(__file__).parent / "profiles"


@dataclass(frozen=True)
class BlockProfile:
    """One block (layer group) of a model, as the split decision sees it."""

    name: str
    flops: int
    """Forward FLOPs of the block (2 per multiply-accumulate, as FlopCounterMode counts)."""
    params: int
    param_bytes: int
    activation_bytes: int
    """Memory for the block's inputs and outputs while it runs (m_{i,l})."""
    out_bytes: int
    """Bytes of the block's own output tensor."""
    cut_bytes: int
    """Bytes crossing a cut right after this block: every tensor a later block still needs."""


@dataclass(frozen=True)
class ModelProfile:
    model: str
    input_size: int
    input_bytes: int
    """Bytes of the raw input tensor (what the leader sends to the first stage)."""
    blocks: tuple[BlockProfile, ...]

    @property
    def total_flops(self) -> int:
        return sum(b.flops for b in self.blocks)

    @property
    def total_params(self) -> int:
        return sum(b.params for b in self.blocks)

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1)

    @classmethod
    def from_json(cls, text: str) -> ModelProfile:
        data = json.loads(text)
        blocks = tuple(BlockProfile(**b) for b in data.pop("blocks"))
        return cls(blocks=blocks, **data)


def profile_path(model: str, input_size: int) -> Path:
    return PROFILE_DIR / f"{model}-{input_size}.json"


def load_profile(model: str, input_size: int) -> ModelProfile:
    """The shipped profile of `model` at `input_size` (see `swarmctl profile`)."""
    path = profile_path(model, input_size)
    if not path.exists():
        known = sorted(p.stem for p in PROFILE_DIR.glob("*.json"))
        raise KeyError(f"no shipped profile for {model}@{input_size}; shipped: {known}")
    return ModelProfile.from_json(path.read_text())
