"""Scoring one decision: stage terms by hand, decoding, and cutting a pipeline short."""

from __future__ import annotations

import numpy as np
import pytest

from policies.env.assignment import Assignment
from policies.env.decision import DecisionState, TaskBlocks, execute
from policies.system_model import UtilityWeights


def two_uav_state(deadline_s: float = 0.3, free_memory: float = 1e9) -> DecisionState:
    """Leader + one follower, a 2-block model: each block 1.5e9 cycles (0.1 s at 15 GHz),
    cuts of 8, 4 and 2 Mbit over 100 Mbit/s links (0.08, 0.04, 0.02 s)."""
    task = TaskBlocks(
        cum_cycles=np.array([0.0, 1.5e9, 3e9]),
        cum_memory=np.array([0.0, 10e6, 20e6]),
        cut_bits=np.array([8e6, 4e6, 2e6]),
    )
    return DecisionState(
        task=task,
        deadline_s=deadline_s,
        compute_hz=np.array([15e9, 15e9]),
        backlog_s=np.array([0.05, 0.02]),
        free_memory_bytes=np.array([free_memory, free_memory]),
        energy_left_j=np.array([1000.0, 1000.0]),
        return_energy_j=np.array([100.0, 100.0]),
        battery_j=np.array([2000.0, 2000.0]),
        rate_bps=np.full((2, 2), 1e8),
        tx_power_w=np.array([0.1, 0.1]),
        energy_efficiency=1e-29,
        weights=UtilityWeights(),
    )


def test_binary_assignment_by_hand() -> None:
    out = execute(two_uav_state(), Assignment((1,), (2,)))
    assert out.executed == Assignment((1,), (2,)) and out.completed
    # leader sends 8 Mbit (0.08 s); follower waits 0.02, computes 0.2, returns 2 Mbit 0.02
    assert out.aoi_s == pytest.approx(0.08 + 0.02 + 0.2 + 0.02)
    # follower: 1e-29 * (15e9)^2 * 3e9 = 6.75 J + 0.1 W * 0.02 s; leader: 0.1 W * 0.08 s
    assert out.energy_j.tolist() == pytest.approx([0.008, 6.752])
    assert out.u1 == pytest.approx(6.76)
    assert out.u2 == pytest.approx(1.0 - 0.32)
    # remaining fractions 0.5, 0.5 (mean 0.5) drop by 0.008/2000 and 6.752/2000
    assert out.u3 == pytest.approx((0.008 / 2000) ** 2 + (6.752 / 2000) ** 2)
    assert out.utility == pytest.approx(-0.05 * 6.76 + 0.68 - out.u3)
    assert out.busy_s.tolist() == pytest.approx([0.0, 0.2])
    assert out.memory_bytes.tolist() == pytest.approx([0.0, 20e6])


def test_local_assignment_sends_nothing() -> None:
    out = execute(two_uav_state(), Assignment((0,), (2,)))
    assert out.aoi_s == pytest.approx(0.05 + 0.2)  # the leader's backlog, then 0.2 s compute
    assert out.energy_j.tolist() == pytest.approx([6.75, 0.0])


def test_deadline_cuts_the_pipeline_short() -> None:
    # leader runs block 1 (0.05 + 0.1 + 0.04 to hand on = 0.19 s), the follower block 2
    # (0.02 + 0.1 + 0.02 = 0.14 s): with tau = 0.17 the leader's stage breaks C7 when it
    # hands on, but returning nothing home (it is the leader) takes 0.15 s and fits
    out = execute(two_uav_state(deadline_s=0.17), Assignment((0, 1), (1, 2)))
    assert out.executed == Assignment((0,), (1,)) and not out.completed
    # incomplete: gamma * 1 block - beta * tau
    assert out.u2 == pytest.approx(0.02 * 1 - 0.17)


def test_memory_cap_c3_refuses_a_stage() -> None:
    out = execute(two_uav_state(free_memory=15e6), Assignment((1,), (2,)))  # needs 20 MB
    assert out.executed == Assignment()
    assert out.utility == pytest.approx(-1.0 * 0.3)  # u2 = -beta tau, nothing spent
    assert execute(two_uav_state(free_memory=15e6), Assignment((1,), (1,))).executed == (
        Assignment((1,), (1,))
    )


def test_decode_joint_actions() -> None:
    # cuts sorted ascending: uav 3 runs (0, 4], uav 1 (4, 9]; uav 2 sits out
    assert Assignment.from_actions([0, 9, 0, 4], 25) == Assignment((3, 1), (4, 9))
    # a tie: the lower index keeps the stage
    assert Assignment.from_actions([0, 5, 5, 7], 25) == Assignment((1, 3), (5, 7))
    # the leader runs first; followers at or below its cut sit out
    assert Assignment.from_actions([6, 3, 6, 10], 25) == Assignment((0, 3), (6, 10))
    # cuts beyond the model are clipped to L
    assert Assignment.from_actions([0, 30], 25) == Assignment((1,), (25,))
    a = Assignment((3, 1), (4, 9))
    assert Assignment.from_actions(a.to_actions(4), 25) == a
    assert a.stages == ((3, 0, 4), (1, 4, 9)) and a.l_completed == 9


def test_assignment_modes() -> None:
    assert Assignment().mode(4, 25) == "none"
    assert Assignment((0,), (25,)).mode(4, 25) == "local"
    assert Assignment((2,), (25,)).mode(4, 25) == "binary"
    assert Assignment((2, 1), (10, 25)).mode(4, 25) == "partial"
    assert Assignment((0, 3, 2, 1), (3, 10, 20, 25)).mode(4, 25) == "swarm"


def test_assignment_rejects_impossible_pipelines() -> None:
    with pytest.raises(ValueError):
        Assignment((1, 1), (3, 5))
    with pytest.raises(ValueError):
        Assignment((1, 2), (5, 5))
    with pytest.raises(ValueError):
        Assignment((1, 0), (3, 5))
