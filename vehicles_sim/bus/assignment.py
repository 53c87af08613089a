"""The subtask assignment the leader publishes per task: a versioned, validated JSON message.

It carries the policy's decision (`policies.env.assignment.Assignment`: UAVs in pipeline
order, one stage end per UAV) plus what the vehicles need to run and account for it. The
stage of `uavs[k]` runs blocks (split_points[k-1], split_points[k]] (Eq. 12, with
split_points[-1] taken as 0), i.e. the Python slice `blocks[a:b]`.
"""

from __future__ import annotations

import json
from typing import Final, Literal, TypedDict, Unpack

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from policies.env.assignment import Assignment
from vehicles_sim.bus.codec import CodecError

VERSION: Final = 1


class AssignmentFields(TypedDict, total=False):
    """`AssignmentMsg`'s fields besides the pipeline, for `AssignmentMsg.of`."""

    v: Literal[1]
    run: str
    task: str
    model: str
    deadline_s: float
    issued_at: float
    policy_version: int


class AssignmentMsg(BaseModel):
    """Which UAVs run which blocks of task `task`, in pipeline order."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)

    v: Literal[1] = VERSION
    run: str = Field(min_length=1)
    task: str = Field(min_length=1)
    model: str = Field(min_length=1)
    """The task type kappa: which DNN the blocks belong to (e.g. "yolov5s")."""
    uavs: tuple[int, ...] = Field(min_length=1)
    split_points: tuple[int, ...]
    deadline_s: float = Field(gt=0)
    """tau_max: the task's AoI budget."""
    issued_at: float
    """The leader's wall clock (time.time()) when it published the assignment."""
    policy_version: int = Field(ge=0)
    """The policy that chose this assignment (the report names it per decision)."""

    @model_validator(mode="after")
    def _check_pipeline(self) -> AssignmentMsg:
        if any(u < 0 for u in self.uavs):
            raise ValueError(f"uavs {self.uavs} hold a negative id")
        Assignment(self.uavs, self.split_points)  # its own checks: one stage end per UAV, ...
        return self

    @property
    def decision(self) -> Assignment:
        return Assignment(self.uavs, self.split_points)

    @classmethod
    def of(cls, decision: Assignment, **fields: Unpack[AssignmentFields]) -> AssignmentMsg:
        return cls(uavs=decision.uavs, split_points=decision.split_points, **fields)

    def stage_of(self, uav: int) -> int:
        """The 0-based pipeline position of `uav`."""
        try:
            return self.uavs.index(uav)
        except ValueError:
            raise KeyError(f"UAV {uav} has no stage in task {self.task}") from None

    def blocks_of(self, uav: int) -> tuple[int, int]:
        """The cuts (a, b) around the blocks `uav` runs: the slice `blocks[a:b]`."""
        k = self.stage_of(uav)
        return (self.split_points[k - 1] if k else 0), self.split_points[k]

    def next_hop(self, uav: int) -> int | None:
        """The UAV that receives `uav`'s cut, or None when its output is the result."""
        k = self.stage_of(uav)
        return self.uavs[k + 1] if k + 1 < len(self.uavs) else None


class AssignmentError(CodecError):
    """An assignment message that is not JSON or does not satisfy the schema."""


def encode_assignment(message: AssignmentMsg) -> bytes:
    return message.model_dump_json().encode()


def decode_assignment(data: bytes) -> AssignmentMsg:
    """Parse and validate; every failure is one `AssignmentError` line naming the field."""
    try:
        raw = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise AssignmentError(f"assignment is not JSON: {exc}") from None
    if not isinstance(raw, dict):
        raise AssignmentError("assignment must be a JSON object")
    if raw.get("v") != VERSION:
        raise AssignmentError(f"assignment version {raw.get('v')!r}, this build reads {VERSION}")
    # JSON has no tuples: lists are accepted for the tuple fields, everything else is strict.
    for name in ("uavs", "split_points"):
        if isinstance(raw.get(name), list):
            raw[name] = tuple(raw[name])
    try:
        return AssignmentMsg.model_validate(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        what = f"assignment field {where!r}" if where else "assignment"
        raise AssignmentError(f"{what}: {first['msg']}") from None
