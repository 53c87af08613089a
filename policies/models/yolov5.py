"""YOLOv5s, v6.x architecture (7.235 M parameters), as its 25 modules.

The blocks are the modules of yolov5s.yaml (depth 0.33, width 0.50), indexed as there:
backbone 0-9 (Conv-BN-SiLU, C3, SPPF), PANet neck 10-23 (upsample, concat with a backbone or
neck tensor, C3), and the Detect head 24 over the P3/P4/P5 outputs 17, 20, 23. The concats
are what makes a cut carry more than one tensor: a cut inside the neck also carries the
backbone outputs 4 and 6 and the neck outputs 10 and 14 that a later concat still reads.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from policies.models.split import INPUT, SplitModel

NUM_CLASSES = 80
STRIDES = (8, 16, 32)
ANCHORS = (
    ((10, 13), (16, 30), (33, 23)),
    ((30, 61), (62, 45), (59, 119)),
    ((116, 90), (156, 198), (373, 326)),
)
"""Anchor boxes in pixels for the P3, P4 and P5 outputs (the COCO defaults)."""


class Conv(nn.Module):
    """Convolution without bias, batch norm, SiLU; 'same' padding for odd kernels."""

    def __init__(self, c_in: int, c_out: int, kernel: int = 1, stride: int = 1,
                 padding: int | None = None) -> None:
        super().__init__()
        pad = kernel // 2 if padding is None else padding
        self.conv = nn.Conv2d(c_in, c_out, kernel, stride, pad, bias=False)
        self.bn = nn.BatchNorm2d(c_out, eps=1e-3, momentum=0.03)
        self.act = nn.SiLU(inplace=True)

    def forward(self, x: Tensor) -> Tensor:
        return self.act(self.bn(self.conv(x)))


class Bottleneck(nn.Module):
    """1x1 then 3x3 convolution, with a residual add in the backbone."""

    def __init__(self, channels: int, shortcut: bool) -> None:
        super().__init__()
        self.cv1 = Conv(channels, channels, 1)
        self.cv2 = Conv(channels, channels, 3)
        self.shortcut = shortcut

    def forward(self, x: Tensor) -> Tensor:
        y = self.cv2(self.cv1(x))
        return x + y if self.shortcut else y


class C3(nn.Module):
    """CSP bottleneck with three convolutions: half the channels go through n bottlenecks."""

    def __init__(self, c_in: int, c_out: int, n: int = 1, shortcut: bool = True) -> None:
        super().__init__()
        hidden = c_out // 2
        self.cv1 = Conv(c_in, hidden, 1)
        self.cv2 = Conv(c_in, hidden, 1)
        self.cv3 = Conv(2 * hidden, c_out, 1)
        self.m = nn.Sequential(*(Bottleneck(hidden, shortcut) for _ in range(n)))

    def forward(self, x: Tensor) -> Tensor:
        return self.cv3(torch.cat((self.m(self.cv1(x)), self.cv2(x)), dim=1))


class SPPF(nn.Module):
    """Spatial pyramid pooling, fast: three chained 5x5 max pools, concatenated."""

    def __init__(self, c_in: int, c_out: int, kernel: int = 5) -> None:
        super().__init__()
        hidden = c_in // 2
        self.cv1 = Conv(c_in, hidden, 1)
        self.cv2 = Conv(4 * hidden, c_out, 1)
        self.pool = nn.MaxPool2d(kernel, 1, kernel // 2)

    def forward(self, x: Tensor) -> Tensor:
        y0 = self.cv1(x)
        y1 = self.pool(y0)
        y2 = self.pool(y1)
        return self.cv2(torch.cat((y0, y1, y2, self.pool(y2)), dim=1))


class Concat(nn.Module):
    """Channel concat of a neck tensor with an earlier (skip) tensor."""

    def forward(self, *xs: Tensor) -> Tensor:
        return torch.cat(xs, dim=1)


class Detect(nn.Module):
    """One 1x1 convolution per scale to (box, objectness, classes) per anchor, decoded to
    boxes in input pixels: (N, sum of 3*H*W over scales, 5 + classes)."""

    def __init__(self, channels: tuple[int, ...], num_classes: int = NUM_CLASSES) -> None:
        super().__init__()
        self.num_outputs = num_classes + 5
        self.m = nn.ModuleList(
            nn.Conv2d(c, len(ANCHORS[0]) * self.num_outputs, 1) for c in channels
        )

    def forward(self, *features: Tensor) -> Tensor:
        return torch.cat([self._decode(i, conv(x)) for i, (conv, x) in
                          enumerate(zip(self.m, features, strict=True))], dim=1)

    def _decode(self, scale: int, raw: Tensor) -> Tensor:
        n, _, ny, nx = raw.shape
        na = len(ANCHORS[scale])
        y = raw.view(n, na, self.num_outputs, ny, nx).permute(0, 1, 3, 4, 2).sigmoid()
        gy, gx = torch.meshgrid(torch.arange(ny, device=raw.device, dtype=raw.dtype),
                                torch.arange(nx, device=raw.device, dtype=raw.dtype),
                                indexing="ij")
        grid = torch.stack((gx, gy), dim=-1).view(1, 1, ny, nx, 2) - 0.5
        anchors = torch.tensor(ANCHORS[scale], device=raw.device, dtype=raw.dtype)
        xy = (y[..., :2] * 2 + grid) * STRIDES[scale]
        wh = (y[..., 2:4] * 2) ** 2 * anchors.view(1, na, 1, 1, 2)
        return torch.cat((xy, wh, y[..., 4:]), dim=-1).reshape(n, -1, self.num_outputs)


PREVIOUS = -2
"""Source marker in the layout below: the block right before (yolov5.yaml's `from: -1`)."""


def yolov5s(num_classes: int = NUM_CLASSES) -> SplitModel:
    spec: list[tuple[str, nn.Module, tuple[int, ...]]] = [
        ("conv", Conv(3, 32, 6, 2, 2), (INPUT,)),
        ("conv", Conv(32, 64, 3, 2), (PREVIOUS,)),
        ("c3", C3(64, 64, 1), (PREVIOUS,)),
        ("conv", Conv(64, 128, 3, 2), (PREVIOUS,)),
        ("c3", C3(128, 128, 2), (PREVIOUS,)),
        ("conv", Conv(128, 256, 3, 2), (PREVIOUS,)),
        ("c3", C3(256, 256, 3), (PREVIOUS,)),
        ("conv", Conv(256, 512, 3, 2), (PREVIOUS,)),
        ("c3", C3(512, 512, 1), (PREVIOUS,)),
        ("sppf", SPPF(512, 512), (PREVIOUS,)),
        ("conv", Conv(512, 256, 1), (PREVIOUS,)),
        ("upsample", nn.Upsample(scale_factor=2, mode="nearest"), (PREVIOUS,)),
        ("concat", Concat(), (PREVIOUS, 6)),
        ("c3", C3(512, 256, 1, shortcut=False), (PREVIOUS,)),
        ("conv", Conv(256, 128, 1), (PREVIOUS,)),
        ("upsample", nn.Upsample(scale_factor=2, mode="nearest"), (PREVIOUS,)),
        ("concat", Concat(), (PREVIOUS, 4)),
        ("c3", C3(256, 128, 1, shortcut=False), (PREVIOUS,)),
        ("conv", Conv(128, 128, 3, 2), (PREVIOUS,)),
        ("concat", Concat(), (PREVIOUS, 14)),
        ("c3", C3(256, 256, 1, shortcut=False), (PREVIOUS,)),
        ("conv", Conv(256, 256, 3, 2), (PREVIOUS,)),
        ("concat", Concat(), (PREVIOUS, 10)),
        ("c3", C3(512, 512, 1, shortcut=False), (PREVIOUS,)),
        ("detect", Detect((128, 256, 512), num_classes), (17, 20, 23)),
    ]
    return SplitModel("yolov5s", [
        (f"{j}.{kind}", module, tuple(j - 1 if s == PREVIOUS else s for s in sources))
        for j, (kind, module, sources) in enumerate(spec)
    ])
