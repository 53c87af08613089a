"""The task-assignment environment: decision state, exact scoring, dynamics, PettingZoo API.

See docs/system-model.md for the interface (agents, spaces, decoding) and the calibration.
"""

from policies.env.assignment import LEADER, Assignment
from policies.env.decision import DecisionState, Outcome, StageTable, execute
from policies.env.observation import observation_dim, observe
from policies.env.scenario import EnvConfig, RouteTargets
from policies.env.swarm_env import SwarmEnv

__all__ = [
    "LEADER",
    "Assignment",
    "DecisionState",
    "EnvConfig",
    "Outcome",
    "RouteTargets",
    "StageTable",
    "SwarmEnv",
    "execute",
    "observation_dim",
    "observe",
]
