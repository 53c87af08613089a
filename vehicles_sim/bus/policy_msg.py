"""Signed policy messages for hot-swap, and the slot a vehicle decides from.

Layout (little endian):

    magic "SWPM" | version u8 | flags u8 (bit 0: signed) | reserved u16 | metadata length u32
    metadata: UTF-8 JSON {"version", "architecture", "obs_shape", "act_shape"}
    weights: safetensors bytes (never pickle: a policy arrives over the network)
    HMAC-SHA256 over everything above (32 bytes, present when signed)

The key comes from a file the run was started with. Pure functions: no socket here.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import struct
import threading
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Generic, TypeVar

from vehicles_sim.bus.private_file import read_private_file

MAGIC = b"SWPM"
VERSION = 1
_SIGNED = 0x01
_PREFIX = struct.Struct("<4sBBHI")
_MAC_LEN = hashlib.sha256().digest_size
MIN_KEY_BYTES = 16
MIN_KEY_DISTINCT = 8
"""Distinct byte values a key needs: 32 random bytes have ~28, a hex string up to 16."""
MAX_KEY_FILE_BYTES = 4096
MAX_POLICY_BYTES = 16 << 20
"""Largest policy message read: the shipped policies are 23 KB to 0.8 MB. Checked before the
HMAC and the safetensors parse, so an oversized push is refused at once (a 100 MB one went
unanswered for over 6 s)."""
META_FIELDS = frozenset({"version", "architecture", "obs_shape", "act_shape"})
"""The metadata a message carries, all of it checked; any other field is refused."""


class PolicyRejected(ValueError):
    """A policy message a vehicle must not run; `reason` is a short code for logs and acks."""

    def __init__(self, reason: str, detail: str):
        self.reason = reason
        super().__init__(f"policy rejected ({reason}): {detail}")


@dataclass(frozen=True)
class PolicyHeader:
    """What a vehicle checks before it swaps: the version and the policy's interface."""

    version: int
    architecture: str
    obs_shape: tuple[int, ...]
    act_shape: tuple[int, ...]


@dataclass(frozen=True)
class PolicyMessage:
    meta: PolicyHeader
    weights: bytes
    """The safetensors file as bytes (load with `safetensors.torch.load`)."""


def load_key(path: Path) -> bytes:
    """The HMAC key: the file's bytes without surrounding whitespace, at least 16 of them.

    Refused, as ssh refuses its keys: anything but a regular file (a FIFO or a device would
    hang or fill memory), a file over `MAX_KEY_FILE_BYTES`, a file group or others may read,
    and a key of fewer than `MIN_KEY_DISTINCT` distinct bytes (one letter repeated)."""
    key = read_private_file(path, "policy key file", MAX_KEY_FILE_BYTES).strip()
    if len(key) < MIN_KEY_BYTES:
        raise ValueError(f"policy key file {path} holds {len(key)} bytes, "
                         f"at least {MIN_KEY_BYTES} are needed")
    if len(set(key)) < MIN_KEY_DISTINCT:
        raise ValueError(f"policy key file {path} has {len(set(key))} distinct bytes; a key "
                         f"needs at least {MIN_KEY_DISTINCT} (e.g. head -c 32 /dev/urandom)")
    return key


def _pack(meta: PolicyHeader, weights: bytes, key: bytes | None) -> bytes:
    body = json.dumps({"version": meta.version, "architecture": meta.architecture,
                       "obs_shape": list(meta.obs_shape), "act_shape": list(meta.act_shape)},
                      separators=(",", ":")).encode()
    flags = _SIGNED if key is not None else 0
    signed = _PREFIX.pack(MAGIC, VERSION, flags, 0, len(body)) + body + weights
    if key is None:
        return signed
    return signed + hmac.digest(key, signed, "sha256")


def sign(meta: PolicyHeader, weights: bytes, key: bytes) -> bytes:
    """A policy message with its HMAC-SHA256 over metadata and weights."""
    return _pack(meta, weights, key)


def encode_unsigned(meta: PolicyHeader, weights: bytes) -> bytes:
    """What a pusher without the key would send; `verify` rejects it as `unsigned`."""
    return _pack(meta, weights, None)


def _shape(value: object, name: str) -> tuple[int, ...]:
    if not isinstance(value, list) or not all(
        isinstance(d, int) and not isinstance(d, bool) and d > 0 for d in value
    ):
        raise PolicyRejected("malformed", f"metadata {name} {value!r} is not a list of sizes")
    return tuple(value)


def _meta(raw: bytes) -> PolicyHeader:
    try:
        meta = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PolicyRejected("malformed", f"metadata is not JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise PolicyRejected("malformed", "metadata must be a JSON object")
    if set(meta) != META_FIELDS:
        raise PolicyRejected("malformed", f"metadata fields {sorted(meta)}, expected "
                             f"{sorted(META_FIELDS)}")
    version, arch = meta.get("version"), meta.get("architecture")
    if not isinstance(version, int) or isinstance(version, bool) or version < 0:
        raise PolicyRejected("malformed", f"metadata version {version!r} is not an integer >= 0")
    if not isinstance(arch, str) or not arch:
        raise PolicyRejected("malformed", f"metadata architecture {arch!r} is not a name")
    return PolicyHeader(version, arch, _shape(meta.get("obs_shape"), "obs_shape"),
                      _shape(meta.get("act_shape"), "act_shape"))


Interfaces = Mapping[str, tuple[tuple[int, ...], tuple[int, ...]]]
"""The architectures a vehicle can build, each with the observation and action shapes its
policy must have."""


def verify(data: bytes, key: bytes, interfaces: Interfaces) -> PolicyMessage:
    """Check signature, then the interface the vehicle runs; `PolicyRejected` says why not.

    The signature is checked before anything in the message is trusted, so a forged
    metadata block is reported as a bad signature, not as a shape mismatch.
    """
    if len(data) < _PREFIX.size:
        raise PolicyRejected("malformed", f"{len(data)} bytes is shorter than the prefix")
    if len(data) > MAX_POLICY_BYTES:
        raise PolicyRejected("too-large", f"{len(data)} bytes; a policy message holds at most "
                             f"{MAX_POLICY_BYTES}")
    magic, version, flags, _, meta_len = _PREFIX.unpack_from(data)
    if magic != MAGIC:
        raise PolicyRejected("malformed", f"magic {magic!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise PolicyRejected("malformed", f"message version {version}, this build reads {VERSION}")
    if not flags & _SIGNED:
        raise PolicyRejected("unsigned", "the message carries no HMAC")
    if len(data) < _PREFIX.size + meta_len + _MAC_LEN:
        raise PolicyRejected("malformed", "metadata length overruns the message")
    signed, mac = data[:-_MAC_LEN], data[-_MAC_LEN:]
    if not hmac.compare_digest(mac, hmac.digest(key, signed, "sha256")):
        raise PolicyRejected("bad-signature", "HMAC-SHA256 does not match (tampered or wrong key)")
    meta = _meta(signed[_PREFIX.size : _PREFIX.size + meta_len])
    if meta.architecture not in interfaces:
        raise PolicyRejected("architecture-mismatch", f"{meta.architecture!r}, this vehicle "
                             f"runs {' or '.join(sorted(interfaces))}")
    obs_shape, act_shape = interfaces[meta.architecture]
    if meta.obs_shape != tuple(obs_shape) or meta.act_shape != tuple(act_shape):
        raise PolicyRejected("shape-mismatch",
                             f"observation {meta.obs_shape} / action {meta.act_shape}, this "
                             f"vehicle needs {tuple(obs_shape)} / {tuple(act_shape)}")
    weights = bytes(signed[_PREFIX.size + meta_len :])
    _check_safetensors(weights)
    return PolicyMessage(meta, weights)


def _check_safetensors(weights: bytes) -> None:
    """Parse the weights' header now, so a broken file is rejected before the swap."""
    from safetensors import SafetensorError
    from safetensors.torch import load

    try:
        load(weights)
    except (SafetensorError, ValueError, RuntimeError) as exc:
        raise PolicyRejected("bad-weights", f"weights are not a safetensors file: {exc}") from None


P = TypeVar("P")
A = TypeVar("A")


class PolicySlot(Generic[P]):
    """The policy a vehicle decides with; swapped whole, between two decisions.

    A decision reads the (version, policy) pair once and uses only that pair, so a swap that
    lands mid-decision takes effect at the next one: no decision mixes two policies.
    """

    def __init__(self, version: int, policy: P):
        self._current = (version, policy)
        self._lock = threading.Lock()
        self.decisions: Counter[int] = Counter()
        """How many decisions each version made (the report's `policy_versions`)."""

    @property
    def version(self) -> int:
        return self._current[0]

    def decide(self, act: Callable[[P], A]) -> tuple[A, int]:
        """Run `act` with the current policy; returns its result and the version behind it."""
        version, policy = self._current
        result = act(policy)
        with self._lock:
            self.decisions[version] += 1
        return result, version

    def swap(self, version: int, policy: P) -> bool:
        """Install a newer policy; False for the running version (a re-sent push)."""
        with self._lock:
            running = self._current[0]
            if version == running:
                return False
            if version < running:
                raise PolicyRejected("stale-version", f"version {version} is older than the "
                                                      f"running {running}")
            self._current = (version, policy)
            return True


@dataclass(frozen=True)
class PolicyAck:
    """A vehicle's answer to a push: the version it now runs, and why it refused, if it did."""

    vehicle: int
    running: int
    pushed: int
    reason: str | None = None
    """None when `pushed` was installed (or already ran); else a `PolicyRejected.reason`."""
    digest: str = ""
    """`message_digest` of the message this answers ("" for a status reply): a refused
    message's version cannot be trusted, so this is how a pusher tells the answer to its
    own push from a late answer to an earlier one (a re-sent tampered push's
    `bad-signature` was once taken for the next push's)."""

    @property
    def accepted(self) -> bool:
        return self.reason is None


def message_digest(data: bytes) -> str:
    """The first 8 bytes of the SHA-256 of a policy message, in hex."""
    return hashlib.sha256(data).hexdigest()[:16]


def encode_ack(ack: PolicyAck) -> bytes:
    return json.dumps({"vehicle": ack.vehicle, "running": ack.running, "pushed": ack.pushed,
                       "reason": ack.reason, "digest": ack.digest},
                      separators=(",", ":")).encode()


def decode_ack(data: bytes) -> PolicyAck:
    """Parse an ack; `ValueError` names what is wrong."""
    try:
        raw = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"policy ack is not JSON: {exc}") from None
    if not isinstance(raw, dict) or set(raw) != {"vehicle", "running", "pushed", "reason",
                                                 "digest"}:
        raise ValueError(f"policy ack must hold vehicle, running, pushed, reason, digest: "
                         f"{raw!r}")
    if not isinstance(raw["digest"], str) or len(raw["digest"]) > 64:
        raise ValueError(f"policy ack digest must be a short string: {raw!r}")
    vehicle, running, pushed = ints = [raw[k] for k in ("vehicle", "running", "pushed")]
    if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in ints):
        raise ValueError(f"policy ack ids and versions must be integers >= 0: {raw!r}")
    if raw["reason"] is not None and not isinstance(raw["reason"], str):
        raise ValueError(f"policy ack reason must be a string or null: {raw!r}")
    return PolicyAck(vehicle, running, pushed, reason=raw["reason"], digest=raw["digest"])
