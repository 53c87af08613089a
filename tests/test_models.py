"""The split models: slices at every split point reproduce the whole forward pass."""

from __future__ import annotations

import pytest
import torch

from policies.models import INPUT_NAME, build_model

SLICE_SIZES = {"alexnet": 224, "vgg16": 32, "yolov5s": 128}
"""Slicing does not depend on the input size, so VGG16 and YOLOv5s (three scales down to
4x4) run small: the tails from all L-1 split points cost several forward passes."""


@pytest.fixture(scope="module")
def yolo320():
    """YOLOv5s; its weights do not depend on the input size, so one build serves all."""
    return build_model("yolov5s", 320, seed=0)


@pytest.mark.parametrize("name", sorted(SLICE_SIZES))
def test_every_split_point_gives_the_whole_models_output(name: str, yolo320) -> None:
    size = SLICE_SIZES[name]
    model = yolo320 if name == "yolov5s" else build_model(name, size, seed=0)
    x = torch.randn(1, 3, size, size, generator=torch.Generator().manual_seed(1))
    whole = model(x)
    states = [model.initial_state(x)]
    for k in range(model.num_blocks):
        states.append(model.run(k, k + 1, states[-1]))
    for cut, state in enumerate(states):
        assert tuple(state) == model.cut_names(cut)
    assert whole.abs().max() > 0.1, "outputs must not vanish, or the comparison says nothing"
    # Same ops on the same tensors in the same order: bit-identical on CPU, not just close.
    assert torch.equal(model.output(states[-1]), whole)
    for split in range(1, model.num_blocks):
        tail = model.run(split, model.num_blocks, states[split])
        assert torch.equal(model.output(tail), whole), f"{name}: split at {split}"


def test_yolo_cut_in_the_neck_carries_the_skip_tensors(yolo320) -> None:
    state = {INPUT_NAME: torch.zeros(1, 3, 320, 320)}
    state = yolo320.run(0, 13, state)
    # After the first concat (12) the neck still needs backbone 4 (P3) and neck 10 later.
    assert list(state) == ["4.c3", "10.conv", "12.concat"]
    assert state["4.c3"].shape == (1, 128, 40, 40)
    assert state["10.conv"].shape == (1, 256, 10, 10)
    assert state["12.concat"].shape == (1, 512, 20, 20)
    assert yolo320.cut_names(yolo320.num_blocks) == ("24.detect",)
    assert yolo320.block_inputs(24) == ("17.c3", "20.c3", "23.c3")


def test_a_cut_state_without_its_skip_tensor_is_refused(yolo320) -> None:
    state = yolo320.run(0, 7, {INPUT_NAME: torch.zeros(1, 3, 64, 64)})
    del state["4.c3"]
    with pytest.raises(ValueError, match="cut 7 carries"):
        yolo320.run(7, 8, state)


def test_yolo_output_is_decoded_boxes_over_three_scales(yolo320) -> None:
    out = yolo320(torch.zeros(1, 3, 320, 320))
    assert out.shape == (1, 3 * (40 * 40 + 20 * 20 + 10 * 10), 85)
    assert out[..., 4:].min() > 0 and out[..., 4:].max() < 1  # sigmoid scores
    # P3 x centres: (2 sigmoid - 0.5 + column) * stride 8, for columns 0..39.
    centres = out[0, :3 * 40 * 40, 0]
    assert centres.min() > -4 and centres.max() < 39 * 8 + 12


def test_seeded_weights_are_reproducible() -> None:
    a, b, c = (build_model("yolov5s", seed=s).state_dict() for s in (7, 7, 8))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not torch.equal(a["blocks.0.conv.weight"], c["blocks.0.conv.weight"])


@pytest.mark.parametrize(("name", "size", "message"), [
    ("resnet50", 224, "unknown model 'resnet50'"),
    ("yolov5s", 100, "multiple of 32"),
    ("alexnet", 32, "at least 63"),
])
def test_bad_model_or_input_size_is_refused(name: str, size: int, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        build_model(name, size)


def test_meta_models_draw_no_weights() -> None:
    model = build_model("vgg16", device="meta")
    assert model.num_blocks == 21 and model.blocks[0][0].weight.is_meta
