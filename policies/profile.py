"""Per-block profiles of the DNN models: the c_{i,l}, m_{i,l} and W_{i,l} of the system model.

Profiles are measured from the real torch modules (`policies.models`) and shipped as JSON in
`policies/profiles/`, so the environment and the oracle read them without running torch
(`measure_profile` imports torch lazily for that reason). Batch size 1, float32.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    from torch import Tensor

PROFILE_DIR = Path(__file__).parent / "profiles"


@dataclass(frozen=True)
class BlockProfile:
    """One block (layer group) of a model, as the split decision sees it."""

    name: str
    flops: int
    """Forward FLOPs of the block (2 per multiply-accumulate, as FlopCounterMode counts)."""
    params: int
    param_bytes: int
    """Bytes of the block's state_dict (weights and buffers such as batch-norm statistics):
    what a follower holds in memory to run the block."""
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

    @property
    def num_blocks(self) -> int:
        return len(self.blocks)

    def cut_bytes_at(self, cut: int) -> int:
        """W at cut 0..L: the input before block 0, else what crosses after block cut-1."""
        return self.input_bytes if cut == 0 else self.blocks[cut - 1].cut_bytes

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


def write_profile(profile: ModelProfile) -> Path:
    """Ship `profile` as `policies/profiles/MODEL-INPUT.json`."""
    path = profile_path(profile.model, profile.input_size)
    path.write_text(profile.to_json() + "\n")
    return path


def measure_profile(model: str, input_size: int | None = None, device: str = "meta"
                    ) -> ModelProfile:
    """Measure `model` block by block by running each block as its own slice.

    FLOPs come from `FlopCounterMode` (convolutions and matrix products, 2 per MAC; pools,
    activations and concats count 0). On the default "meta" device torch propagates shapes
    without computing, so FLOPs and bytes are exact and a VGG16 profile takes milliseconds;
    any real device gives the same numbers (a test checks this on YOLOv5s).
    """
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from policies.models import build_model, check_input_size

    size = check_input_size(model, input_size)
    net = build_model(model, size, device=device)
    x = torch.zeros(1, 3, size, size, device=device)
    state = net.initial_state(x)
    blocks = []
    for j, name in enumerate(net.block_names):
        inputs = [state[k] for k in net.block_inputs(j)]
        with FlopCounterMode(display=False) as counter:
            state = net.run(j, j + 1, state)
        out = state[name]
        module = net.blocks[j]
        blocks.append(BlockProfile(
            name=name,
            flops=int(counter.get_total_flops()),
            params=sum(p.numel() for p in module.parameters()),
            param_bytes=sum(_nbytes(t) for t in module.state_dict().values()),
            activation_bytes=sum(_nbytes(t) for t in inputs) + _nbytes(out),
            out_bytes=_nbytes(out),
            cut_bytes=sum(_nbytes(t) for t in state.values()),
        ))
    return ModelProfile(model=model, input_size=size, input_bytes=_nbytes(x),
                        blocks=tuple(blocks))


def _nbytes(t: Tensor) -> int:
    return t.numel() * t.element_size()


@dataclass(frozen=True)
class PublishedTotal:
    """A model's totals as its authors publish them, in the unit they use."""

    compute: float
    unit: Literal["MAC", "FLOP"]
    """torchvision quotes multiply-accumulates (as "GFLOPS"); YOLOv5 quotes thop's 2 x MAC."""
    params: float
    source: str

    @property
    def flops(self) -> float:
        """The compute in FlopCounterMode's unit (2 FLOPs per MAC)."""
        return 2 * self.compute if self.unit == "MAC" else self.compute


PUBLISHED: dict[tuple[str, int], PublishedTotal] = {
    ("alexnet", 224): PublishedTotal(0.714e9, "MAC", 61.10e6, "torchvision AlexNet_Weights"),
    ("vgg16", 224): PublishedTotal(15.47e9, "MAC", 138.36e6, "torchvision VGG16_Weights"),
    ("yolov5s", 640): PublishedTotal(16.5e9, "FLOP", 7.235e6, "ultralytics/yolov5 v6 README"),
}
"""Published totals that the measured profiles must match within 1 %."""
