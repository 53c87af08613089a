"""The decision path's compiled stage equations (`policies.stage_kernel`) against the numpy
`stage_terms` they replace there: the same floats, to the last bit, at every swarm size and
DNN the project profiles."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from policies.env.assignment import LEADER
from policies.env.decision import DecisionState, stage_terms
from policies.pipeline import VALUE_SCALE, terminal_constants
from policies.stage_kernel import StageModel
from tests.test_pipeline import states

MODELS = [("alexnet", 224), ("yolov5s", 640), ("vgg16", 224), ("yolov5s", 320)]


def harsh(state: DecisionState) -> DecisionState:
    """The same state with every kind of infeasible stage in it: dead links (rate 0) from
    the last UAV to everyone, a UAV barely able to fly home, one whose backlog nearly
    fills the deadline."""
    n = state.n_uavs
    rate, left = state.rate_bps.copy(), state.energy_left_j.copy()
    backlog = state.backlog_s.copy()
    rate[n - 1, :] = 0.0
    left[n // 2] = state.return_energy_j[n // 2] * 1.0001
    backlog[(n - 1) // 2] = 0.95 * state.deadline_s
    return dataclasses.replace(state, rate_bps=rate, energy_left_j=left, backlog_s=backlog)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("n_uavs", [2, 5, 9, 32, 64])
def test_step_terms_are_stage_terms_to_the_last_bit(n_uavs: int, model: tuple[str, int]) -> None:
    """Every holder, from every third cut: the value in both channels and the mask, on
    drawn states and on each made `harsh`."""
    drawn = list(states(n_uavs, 2 if n_uavs < 32 else 1, seed=70 + n_uavs, model=model))
    for state in [*drawn, *(harsh(s) for s in drawn)]:
        m = StageModel(state)
        n_cuts = state.n_blocks + 1
        for holder in range(n_uavs):
            for start in range(0, n_cuts, 3):
                want = stage_terms(state, np.array(holder), np.array(start),
                                   np.arange(n_cuts)[:, None], np.arange(n_uavs)[None, :])
                value, feasible = m.step_terms(holder, start)
                assert np.array_equal(value, np.broadcast_to(want.value, value.shape))
                assert np.array_equal(feasible, np.broadcast_to(want.feasible, feasible.shape))
                assert feasible.dtype == np.bool_


@pytest.mark.parametrize("n_uavs", [3, 16])
def test_the_one_stage_estimate_is_the_best_stage_home_plus_where_it_ends(n_uavs: int) -> None:
    """to_go[0, channel, v, b]: max over c > b of v's stage (b, c] sent home plus the terminal
    constant where the channel may end (c < L for channel 0, c = L for channel 1), each stage
    scored by its own `stage_terms` call; -inf where no stage of v from b can end there."""
    drawn = list(states(n_uavs, 1, seed=90 + n_uavs, model=("yolov5s", 640)))
    for state in [*drawn, *(harsh(s) for s in drawn)]:
        n_blocks = state.n_blocks
        const = terminal_constants(state)
        rows, to_go, first_value, first_feasible = StageModel(state).lookahead(const,
                                                                               VALUE_SCALE)
        assert rows.shape == (n_uavs, 4 * (n_blocks + 1)) and rows.dtype == np.float32
        for v in range(n_uavs):
            for b in range(n_blocks + 1):
                best = [-np.inf, -np.inf]
                for c in range(b + 1, n_blocks + 1):
                    home = stage_terms(state, np.array(v), np.array(b), np.array(c),
                                       np.array(LEADER))
                    if c < n_blocks:
                        best[0] = max(best[0], float(home.value[0]) + const[c])
                    else:
                        best[1] = max(best[1], float(home.value[1]) + const[c])
                assert to_go[0, 0, v, b] == best[0] and to_go[0, 1, v, b] == best[1]
        first = stage_terms(state, np.array(LEADER), np.array(0),
                            np.arange(n_blocks + 1)[:, None], np.arange(n_uavs)[None, :])
        assert np.array_equal(first_value, first.value)
        assert np.array_equal(first_feasible, first.feasible)


def test_a_state_of_mismatched_sizes_is_refused_before_the_kernel_reads_it() -> None:
    """The kernel checks no index: a rate matrix or a block table of the wrong size (a
    corrupt or hostile state) is a ValueError, not a read out of bounds."""
    state = next(iter(states(4, 1, seed=3)))
    for bad in (dataclasses.replace(state, rate_bps=state.rate_bps[:3, :3]),
                dataclasses.replace(state, backlog_s=state.backlog_s[:2]),
                dataclasses.replace(state, task=dataclasses.replace(
                    state.task, cut_bits=state.task.cut_bits[:-1]))):
        with pytest.raises(ValueError, match="arrays of other sizes"):
            StageModel(bad)
    model = StageModel(state)
    for holder, start in ((4, 0), (-1, 0), (0, state.n_blocks + 1)):
        with pytest.raises(ValueError, match="no holder"):
            model.step_terms(holder, start)
