"""The anytime beam search against the exact oracle and the environment's own scoring."""

from __future__ import annotations

import pytest

from policies.env.decision import StageTable, execute
from policies.evaluate import state_seed
from policies.oracle import solve
from policies.search import beam_search
from policies.train import EnvSpec
from tests.test_oracle import CASES, random_state


@pytest.mark.parametrize(("seed", "n_uavs", "n_blocks", "task_gb"), CASES[:10])
def test_an_unbounded_search_is_exhaustive_and_finds_the_oracles_optimum(
        seed: int, n_uavs: int, n_blocks: int, task_gb: float) -> None:
    state = random_state(seed, n_uavs, n_blocks, task_gb).state
    found = beam_search(state, budget_s=60.0)
    assert found.exhaustive
    assert found.utility == pytest.approx(solve(StageTable.build(state)).utility, abs=1e-9)
    assert execute(state, found.assignment).utility == pytest.approx(found.utility, abs=1e-9)


def test_any_budget_gives_a_scored_pipeline_and_more_budget_is_never_worse() -> None:
    """A zero budget still runs the first pass (width 1); a larger budget runs it too, so
    its answer can only be better. On these N = 9 states the width-1 pass alone misses
    the optimum somewhere and the full search finds it in every state."""
    env = EnvSpec(n_uavs=9).make()
    first_short = 0
    for k in range(12):
        env.reset(seed=state_seed(3, k))
        state = env.decision
        quick, long = beam_search(state, 0.0), beam_search(state, 60.0, max_width=256)
        assert quick.width == 1 and quick.expansions > 0
        for found in (quick, long):
            assert execute(state, found.assignment).utility == pytest.approx(found.utility,
                                                                             abs=1e-9)
        assert long.utility >= quick.utility
        best = solve(StageTable.build(state)).utility
        assert long.utility == pytest.approx(best, abs=1e-9)
        first_short += quick.utility < best - 1e-9
    assert first_short >= 1, "the width-1 pass should not be the optimum everywhere"
