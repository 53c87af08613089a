"""The task models of the paper (AlexNet, VGG16, YOLOv5s) as splittable block sequences.

`build_model(name, input_size, seed)` gives a `SplitModel` in eval mode with seeded random
weights; see `docs/models.md` for the blocks of each model and where its cuts lie.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from policies.models.alexnet import alexnet
from policies.models.split import INPUT, INPUT_NAME, CutState, SplitModel, init_weights
from policies.models.vgg import vgg16
from policies.models.yolov5 import yolov5s

__all__ = [
    "INPUT", "INPUT_NAME", "MODELS", "CutState", "ModelSpec", "SplitModel", "build_model",
    "check_input_size", "model_spec",
]


@dataclass(frozen=True)
class ModelSpec:
    """How to build one model and which square input sizes it accepts."""

    factory: Callable[[], SplitModel]
    default_input: int
    min_input: int
    """Smallest side for which every layer still has a non-empty output."""
    input_multiple: int = 1
    """The side must be a multiple of this (YOLOv5s: its largest stride, 32)."""


MODELS: dict[str, ModelSpec] = {
    "alexnet": ModelSpec(alexnet, default_input=224, min_input=63),
    "vgg16": ModelSpec(vgg16, default_input=224, min_input=32),
    "yolov5s": ModelSpec(yolov5s, default_input=640, min_input=32, input_multiple=32),
}


def model_spec(name: str) -> ModelSpec:
    """The spec of model `name`, or ValueError listing the known names."""
    if name not in MODELS:
        raise ValueError(f"unknown model '{name}'; known: {', '.join(MODELS)}")
    return MODELS[name]


def check_input_size(name: str, input_size: int | None) -> int:
    """The input side to use (the model's default for None), or ValueError saying why not."""
    spec = model_spec(name)
    if input_size is None:
        return spec.default_input
    if input_size < spec.min_input or input_size % spec.input_multiple:
        rule = f"at least {spec.min_input}"
        if spec.input_multiple > 1:
            rule += f" and a multiple of {spec.input_multiple}"
        raise ValueError(f"{name} takes square inputs {rule}, not {input_size}")
    return input_size


def build_model(name: str, input_size: int | None = None, seed: int = 0,
                device: str | torch.device = "cpu") -> SplitModel:
    """Model `name` in eval mode, weights drawn from `seed`.

    The input size is only checked here (the modules take any accepted size). On the "meta"
    device no weights are drawn: that is for profiling shapes and FLOPs without compute.
    """
    check_input_size(name, input_size)
    with torch.device("meta"):
        model = MODELS[name].factory()
    if torch.device(device).type != "meta":
        model = model.to_empty(device=device)
        init_weights(model, seed)
    return model.eval()
