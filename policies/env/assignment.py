"""The split decision for one DNN task: which UAVs run which blocks, in pipeline order.

This is the interface between every policy (oracle, baselines, learned actors) and whatever
executes the decision (the environment, the onboard compute nodes).

Blocks are numbered 1..L; a cut c sits after block c, so a stage between cuts a < b runs
blocks (a, b], i.e. the Python slice `blocks[a:b]`. UAV 0 is the leader, which holds the raw
data; UAVs 1..N-1 are the followers.

Joint action (one `Discrete(L+1)` per UAV): 0 = "not in this task", c in 1..L = "I run the
blocks up to cut c". Sorting the chosen cuts ascending gives the pipeline. Ties: the lower
UAV index keeps the stage and the others sit out (their stage would be empty). The leader, if
it takes part, always runs first (it holds the data): followers whose cut is not above the
leader's are dropped. Blocks after the largest cut are not run, so l_completed = largest cut.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

LEADER = 0
"""Index of the leader UAV (the agent `uav_0`)."""

AssignmentMode = Literal["none", "local", "binary", "partial", "swarm"]


@dataclass(frozen=True)
class Assignment:
    """An ordered pipeline: stage k is UAV `uavs[k]` running blocks (split_points[k-1],
    split_points[k]] with split_points[-1] taken as 0.

    The paper's split points p_{i,n'} are `split_points[:-1]`; its last stage always ends at
    L, while ours may end earlier (an incomplete task, l_completed < L).
    """

    uavs: tuple[int, ...] = ()
    split_points: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if len(self.uavs) != len(self.split_points):
            raise ValueError("one split point (stage end) per stage")
        if len(set(self.uavs)) != len(self.uavs):
            raise ValueError(f"a UAV runs at most one stage: {self.uavs}")
        if any(b <= a for a, b in zip((0, *self.split_points), self.split_points, strict=False)):
            raise ValueError(f"stage ends must increase from 1: {self.split_points}")
        if LEADER in self.uavs[1:]:
            raise ValueError("the leader holds the data, so it can only be the first stage")

    @property
    def l_completed(self) -> int:
        """Number of blocks the pipeline runs (the largest cut, 0 when empty)."""
        return self.split_points[-1] if self.split_points else 0

    @property
    def stages(self) -> tuple[tuple[int, int, int], ...]:
        """(uav, first cut, last cut) per stage: the UAV runs blocks (first, last]."""
        starts = (0, *self.split_points[:-1])[: len(self.uavs)]
        return tuple(zip(self.uavs, starts, self.split_points, strict=True))

    def prefix(self, n_stages: int) -> Assignment:
        """The first `n_stages` stages (what runs when a later stage breaks a constraint)."""
        return Assignment(self.uavs[:n_stages], self.split_points[:n_stages])

    def mode(self, n_uavs: int, n_blocks: int) -> AssignmentMode:
        """The paper's assignment modes (Sec. 3.2): swarm = a pipeline over every follower,
        partial = over some, binary = the whole task on one follower; `local` = the leader
        runs it alone, `none` = not assigned. A pipeline that stops before L counts by its
        UAVs like any other."""
        followers = {u for u in self.uavs if u != LEADER}
        if not self.uavs:
            return "none"
        if self.uavs == (LEADER,):
            return "local"
        if len(followers) == n_uavs - 1 and n_uavs > 2:
            return "swarm"
        if len(self.uavs) == 1 and self.l_completed == n_blocks:
            return "binary"
        return "partial"

    @classmethod
    def from_actions(cls, actions: Sequence[int], n_blocks: int) -> Assignment:
        """Decode a joint action (index = UAV, value = cut or 0) into the pipeline.

        Cuts above `n_blocks` (a model with fewer blocks than the action space) are clipped.
        """
        chosen = sorted((min(int(c), n_blocks), uav) for uav, c in enumerate(actions) if int(c) > 0)
        leader_cut = min(int(actions[LEADER]), n_blocks) if len(actions) else 0
        uavs: list[int] = [LEADER] if leader_cut > 0 else []
        cuts: list[int] = [leader_cut] if leader_cut > 0 else []
        for cut, uav in chosen:
            if uav == LEADER or cut <= (cuts[-1] if cuts else 0):
                continue
            uavs.append(uav)
            cuts.append(cut)
        return cls(tuple(uavs), tuple(cuts))

    def to_actions(self, n_uavs: int) -> tuple[int, ...]:
        """The joint action that decodes back to this assignment."""
        actions = [0] * n_uavs
        for uav, cut in zip(self.uavs, self.split_points, strict=True):
            actions[uav] = cut
        return tuple(actions)
