"""VGG16 (configuration D, 138.36 M parameters) as 21 split blocks.

A block is each 3x3 convolution with its ReLU (13), each max pool (5) and each fully connected
layer (3), the layers of the paper's Fig. 2. The last pool holds the adaptive average pool
and the flatten, so the cut after it is the 25088-vector the classifier reads.
"""

from __future__ import annotations

from torch import nn

from policies.models.split import SplitModel

STAGES = ((64, 64), (128, 128), (256, 256, 256), (512, 512, 512), (512, 512, 512))
"""Output channels of the convolutions in each of the five stages (configuration D)."""


def vgg16(num_classes: int = 1000) -> SplitModel:
    layers: list[tuple[str, nn.Module]] = []
    c_in = 3
    for s, widths in enumerate(STAGES, start=1):
        for k, c_out in enumerate(widths, start=1):
            conv = nn.Sequential(nn.Conv2d(c_in, c_out, 3, padding=1), nn.ReLU(inplace=True))
            layers.append((f"conv{s}_{k}", conv))
            c_in = c_out
        pool: nn.Module = nn.MaxPool2d(2, 2)
        if s == len(STAGES):
            pool = nn.Sequential(pool, nn.AdaptiveAvgPool2d(7), nn.Flatten())
        layers.append((f"pool{s}", pool))
    layers += [
        ("fc6", nn.Sequential(nn.Linear(512 * 7 * 7, 4096), nn.ReLU(inplace=True), nn.Dropout())),
        ("fc7", nn.Sequential(nn.Linear(4096, 4096), nn.ReLU(inplace=True), nn.Dropout())),
        ("fc8", nn.Linear(4096, num_classes)),
    ]
    return SplitModel("vgg16", [(name, m, (j - 1,)) for j, (name, m) in enumerate(layers)])
