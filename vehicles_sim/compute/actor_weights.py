"""Policy message weights back into a `Policy` (the vehicle's side; the operator's side,
a checkpoint turned into such weights, is `swarmctl.dnn.policy_push.checkpoint_weights`).

The bus's policy message carries one safetensors file (signed with the metadata). The
actor's own description (`policy.json`: actor kind, widths, agent order) travels inside that
file's safetensors metadata, so a vehicle rebuilds exactly the network that was trained,
from signed bytes only: no pickle, no file outside the message.
"""

from __future__ import annotations

import json
import struct

from safetensors.torch import load

from policies.checkpoint import (
    PolicyMeta,
    build_actor,
)
from policies.policy import AgentDecisionSource, Policy
from policies.runtime import ActorPolicy
from policies.set_actor import KIND as SET_KIND
from policies.set_actor import (
    set_architecture,
    set_policy_from,
)

POLICY_JSON = "policy.json"
"""The safetensors metadata entry holding the checkpoint's `policy.json` text."""


Shape = tuple[int, ...]


def _metadata(data: bytes) -> dict[str, str]:
    """The `__metadata__` of a safetensors file: an 8-byte header length, then JSON."""
    (length,) = struct.unpack_from("<Q", data)
    header = json.loads(data[8 : 8 + length])
    return header.get("__metadata__") or {}


def policy_from_weights(data: bytes, architecture: str | None = None, *,
                        env: AgentDecisionSource | None = None) -> Policy:
    """Rebuild the actor a checkpoint described and load its weights (verified bytes only).

    `architecture` is what the signed message declared: weights that describe another
    actor are refused. `env` is the decider's environment (the pipeline decoder reads
    `env.decision`); a vehicle that only holds the policy passes none."""
    text = _metadata(data).get(POLICY_JSON)
    if text is None:
        raise ValueError(f"the weights carry no {POLICY_JSON} metadata")
    described = json.loads(text)
    if isinstance(described, dict) and described.get("kind") == SET_KIND:
        actor = set_architecture(str(described.get("config", {}).get("actor")))
        if architecture is not None and actor != architecture:
            raise ValueError(f"the message declares a {architecture!r} actor, its weights "
                             f"describe a {actor!r} one")
        return set_policy_from(described, load(data), "pushed weights", env)
    meta = PolicyMeta.from_json(text)
    if architecture is not None and meta.config.actor != architecture:
        raise ValueError(f"the message declares a {architecture!r} actor, its weights "
                         f"describe a {meta.config.actor!r} one")
    network = build_actor(meta)
    network.load_state_dict(load(data))
    return ActorPolicy(network, meta.agents, meta.config.decoder, env)
