"""A DNN as an ordered list of blocks that can run from any cut to any later cut.

The paper splits a task's model at split points p_{i,n'} into serial subtasks (Sec. 3.1); a
follower runs the blocks between two split points on the tensors that cross the first cut.
A model here is a small DAG: block j reads the outputs of earlier blocks (`sources[j]`, with
`INPUT` for the raw input), so skip connections (YOLOv5s' backbone → neck concats) are part of
the cut. Cut k lies before block k; cut 0 carries the input, cut L the model's output, and the
split points are cuts 1..L-1.

A cut state is a flat `dict[str, Tensor]` keyed by the producing block's name (`"input"` for
the raw input) in ascending block order, so it can be shipped as named tensors over a bus.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

INPUT = -1
"""Source index of the model's raw input."""
INPUT_NAME = "input"

CutState = dict[str, Tensor]


class SplitModel(nn.Module):
    """Ordered blocks with explicit data dependencies; runs any slice `[start, stop)`."""

    def __init__(
        self,
        name: str,
        blocks: Sequence[tuple[str, nn.Module, tuple[int, ...]]],
    ) -> None:
        """`blocks` holds (name, module, sources) in execution order; sources index earlier
        blocks (or `INPUT`), and the module is called with those tensors in that order."""
        super().__init__()
        self.name = name
        self.block_names: tuple[str, ...] = tuple(b[0] for b in blocks)
        self.blocks = nn.ModuleList(b[1] for b in blocks)
        self.sources: tuple[tuple[int, ...], ...] = tuple(b[2] for b in blocks)
        if len(set(self.block_names)) != len(blocks) or INPUT_NAME in self.block_names:
            raise ValueError(f"{name}: block names must be unique and not '{INPUT_NAME}'")
        for j, srcs in enumerate(self.sources):
            if not srcs or any(not INPUT <= s < j for s in srcs):
                raise ValueError(f"{name}: block {j} reads {srcs}, not earlier blocks")
        self._last_use = self._last_uses()
        self._cuts = tuple(self._crossing(k) for k in range(self.num_blocks + 1))

    @property
    def num_blocks(self) -> int:
        """L: the number of blocks; the cuts are 0..L and the split points 1..L-1."""
        return len(self.blocks)

    def tensor_name(self, producer: int) -> str:
        return INPUT_NAME if producer == INPUT else self.block_names[producer]

    def cut_names(self, cut: int) -> tuple[str, ...]:
        """Names of the tensors that cross `cut`, in the order a cut state holds them."""
        return tuple(self.tensor_name(p) for p in self._cuts[cut])

    def block_inputs(self, block: int) -> tuple[str, ...]:
        """Names of the tensors that `block` reads, in call order."""
        return tuple(self.tensor_name(s) for s in self.sources[block])

    def initial_state(self, x: Tensor) -> CutState:
        """The cut before block 0: the raw input batch (N, 3, H, W)."""
        if x.dim() != 4 or x.shape[1] != 3:
            raise ValueError(f"{self.name}: expected an (N, 3, H, W) input, got {tuple(x.shape)}")
        return {INPUT_NAME: x}

    @torch.no_grad()
    def run(self, start: int, stop: int, state: CutState) -> CutState:
        """Run blocks [start, stop) on the tensors crossing cut `start`; return exactly the
        tensors crossing cut `stop` (a later block or the output still needs each of them)."""
        if not 0 <= start <= stop <= self.num_blocks:
            raise ValueError(f"{self.name}: bad slice [{start}, {stop}) of {self.num_blocks}")
        if set(state) != set(self.cut_names(start)):
            raise ValueError(
                f"{self.name}: cut {start} carries {self.cut_names(start)}, got {tuple(state)}"
            )
        live = {p: state[self.tensor_name(p)] for p in self._cuts[start]}
        for j in range(start, stop):
            live[j] = self.blocks[j](*(live[s] for s in self.sources[j]))
            for s in set(self.sources[j]):
                if self._last_use[s] == j:
                    del live[s]
        return {self.tensor_name(p): live[p] for p in self._cuts[stop]}

    def output(self, state: CutState) -> Tensor:
        """The model's result from the state at the last cut."""
        return state[self.block_names[-1]]

    def forward(self, x: Tensor) -> Tensor:
        return self.output(self.run(0, self.num_blocks, self.initial_state(x)))

    def _last_uses(self) -> dict[int, int]:
        """For each producer, the last block that reads it (the last block's output: L)."""
        last = {p: -1 for p in range(INPUT, self.num_blocks)}
        for j, srcs in enumerate(self.sources):
            for s in srcs:
                last[s] = j
        last[self.num_blocks - 1] = self.num_blocks
        dead = [self.tensor_name(p) for p, use in last.items() if use == -1]
        if dead:
            raise ValueError(f"{self.name}: outputs nobody reads: {dead}")
        return last

    def _crossing(self, cut: int) -> tuple[int, ...]:
        return tuple(p for p in range(INPUT, cut) if self._last_use[p] >= cut)


def init_weights(model: nn.Module, seed: int) -> None:
    """Seeded random weights (no pretrained weights can be downloaded here).

    He-normal convolutions and linear layers keep activations at unit scale through the deep
    stacks, so the outputs that the slice tests compare are not vanishingly small; batch norms
    start as identities. A private generator leaves torch's global RNG alone.
    """
    gen = torch.Generator().manual_seed(seed)
    for m in model.modules():
        if isinstance(m, nn.Conv2d | nn.Linear):
            nn.init.kaiming_normal_(m.weight, nonlinearity="relu", generator=gen)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.BatchNorm2d):
            m.reset_parameters()
