"""AlexNet (the single-tower variant of torchvision: 61.10 M parameters) as 11 split blocks.

A block is one layer as the paper's Fig. 2 plots it: each convolution with its ReLU, each
max pool, each fully connected layer with its ReLU (and the dropout before it). The last pool
also holds the adaptive average pool and the flatten, so the cut after it is the 9216-vector
that the classifier reads.
"""

from __future__ import annotations

from torch import nn

from policies.models.split import SplitModel


def _conv(c_in: int, c_out: int, kernel: int, stride: int = 1, padding: int = 0) -> nn.Module:
    return nn.Sequential(nn.Conv2d(c_in, c_out, kernel, stride, padding), nn.ReLU(inplace=True))


def _fc(n_in: int, n_out: int) -> nn.Module:
    return nn.Sequential(nn.Dropout(0.5), nn.Linear(n_in, n_out), nn.ReLU(inplace=True))


def alexnet(num_classes: int = 1000) -> SplitModel:
    layers: list[tuple[str, nn.Module]] = [
        ("conv1", _conv(3, 64, 11, 4, 2)),
        ("pool1", nn.MaxPool2d(3, 2)),
        ("conv2", _conv(64, 192, 5, padding=2)),
        ("pool2", nn.MaxPool2d(3, 2)),
        ("conv3", _conv(192, 384, 3, padding=1)),
        ("conv4", _conv(384, 256, 3, padding=1)),
        ("conv5", _conv(256, 256, 3, padding=1)),
        ("pool5", nn.Sequential(nn.MaxPool2d(3, 2), nn.AdaptiveAvgPool2d(6), nn.Flatten())),
        ("fc6", _fc(256 * 6 * 6, 4096)),
        ("fc7", _fc(4096, 4096)),
        ("fc8", nn.Linear(4096, num_classes)),
    ]
    return SplitModel("alexnet", [(name, m, (j - 1,)) for j, (name, m) in enumerate(layers)])
