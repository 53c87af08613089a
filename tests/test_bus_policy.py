"""Signed policy messages and the policy slot: pure functions, no sockets."""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import threading
from pathlib import Path

import pytest
import torch
from safetensors.torch import load, save

from vehicles_sim.bus.policy_msg import (
    PolicyAck,
    PolicyHeader,
    PolicyRejected,
    PolicySlot,
    decode_ack,
    encode_ack,
    encode_unsigned,
    load_key,
    sign,
    verify,
)

KEY = b"k" * 32
META = PolicyHeader(version=4, architecture="gdm-actor", obs_shape=(17,), act_shape=(25,))
WEIGHTS = save({"eps.0.weight": torch.arange(6.0).reshape(2, 3), "eps.0.bias": torch.ones(2)})


def _reason(data: bytes, key: bytes = KEY, obs: tuple[int, ...] = (17,),
            act: tuple[int, ...] = (25,), architecture: str = "gdm-actor") -> str:
    with pytest.raises(PolicyRejected) as info:
        verify(data, key, {architecture: (obs, act)})
    return info.value.reason


def test_signed_policy_verifies_and_carries_weights_and_metadata() -> None:
    msg = verify(sign(META, WEIGHTS, KEY), KEY, {"gdm-actor": ((17,), (25,))})
    assert msg.meta == META
    assert torch.equal(load(msg.weights)["eps.0.weight"], torch.arange(6.0).reshape(2, 3))


def test_signature_is_hmac_sha256_over_everything_before_it() -> None:
    import hashlib
    import hmac

    data = sign(META, WEIGHTS, KEY)
    assert data[-32:] == hmac.new(KEY, data[:-32], hashlib.sha256).digest()


@pytest.mark.parametrize("where", [12, 40, -40], ids=["metadata", "weights-head", "weights-tail"])
def test_any_flipped_byte_is_a_bad_signature(where: int) -> None:
    data = bytearray(sign(META, WEIGHTS, KEY))
    data[where] ^= 0x01
    assert _reason(bytes(data)) == "bad-signature"


def test_forged_metadata_with_matching_shapes_is_still_rejected() -> None:
    data = sign(META, WEIGHTS, KEY).replace(b'"version":4', b'"version":9')
    assert _reason(data) == "bad-signature"


def test_wrong_key_unsigned_and_truncated_messages_are_rejected() -> None:
    assert _reason(sign(META, WEIGHTS, KEY), key=b"x" * 32) == "bad-signature"
    assert _reason(encode_unsigned(META, WEIGHTS)) == "unsigned"
    assert _reason(sign(META, WEIGHTS, KEY)[:10]) == "malformed"
    assert _reason(b"PICKLE" + bytes(40)) == "malformed"


def test_mismatched_interface_is_rejected_after_the_signature() -> None:
    data = sign(META, WEIGHTS, KEY)
    assert _reason(data, obs=(18,)) == "shape-mismatch"
    assert _reason(data, act=(5, 5)) == "shape-mismatch"
    assert _reason(data, architecture="mlp") == "architecture-mismatch"


def test_an_oversized_push_is_refused_before_its_signature_is_computed() -> None:
    """Issue 17, case 5: a signed 100 MB push got no ack in 6 s. The size is the first
    thing read: even under the wrong key the answer is too-large, not bad-signature."""
    from vehicles_sim.bus.policy_msg import MAX_POLICY_BYTES

    huge = sign(META, WEIGHTS + bytes(MAX_POLICY_BYTES), KEY)
    assert _reason(huge) == "too-large"
    assert _reason(huge, key=b"x" * 32) == "too-large"
    big = save({"w": torch.zeros(1 << 20)})  # 4 MiB of real weights pass
    assert verify(sign(META, big, KEY), KEY, {"gdm-actor": ((17,), (25,))}).meta == META


@pytest.mark.parametrize("extra", [{"act_shape": None}, {"note": "x"}, {"obs_shape": [17.0]}])
def test_every_metadata_field_is_checked_and_no_other_is_taken(extra: dict) -> None:
    body = {"version": 4, "architecture": "gdm-actor", "obs_shape": [17], "act_shape": [25],
            **extra}
    body = {k: v for k, v in body.items() if v is not None}
    raw = sign(META, WEIGHTS, KEY)
    meta_len = int.from_bytes(raw[8:12], "little")
    forged = json.dumps(body, separators=(",", ":")).encode()
    unsigned = raw[:8] + len(forged).to_bytes(4, "little") + forged + raw[12 + meta_len:-32]
    assert _reason(unsigned + hmac.digest(KEY, unsigned, hashlib.sha256)) == "malformed"


def test_signed_garbage_weights_are_rejected_before_a_swap() -> None:
    assert _reason(sign(META, b"\x10" + bytes(20), KEY)) == "bad-weights"


@pytest.mark.parametrize(
    "meta",
    [PolicyHeader(-1, "a", (1,), (1,)), PolicyHeader(1, "", (1,), (1,)),
     PolicyHeader(1, "a", (0,), (1,))],
)
def test_signed_but_invalid_metadata_is_malformed(meta: PolicyHeader) -> None:
    assert _reason(sign(meta, WEIGHTS, KEY), obs=meta.obs_shape, act=meta.act_shape) == "malformed"


def test_load_key_strips_whitespace_and_refuses_short_or_missing_files(tmp_path: Path) -> None:
    path = tmp_path / "policy.key"
    path.write_bytes(b"0123456789abcdef0123\n")
    path.chmod(0o600)
    assert load_key(path) == b"0123456789abcdef0123"
    path.write_bytes(b"short\n")
    with pytest.raises(ValueError, match="holds 5 bytes"):
        load_key(path)
    with pytest.raises(ValueError, match="No such file"):
        load_key(tmp_path / "missing.key")


def test_load_key_refuses_what_ssh_would_and_a_key_of_one_letter(tmp_path: Path) -> None:
    """Issue 17, case 12: any size was read (/dev/zero: MemoryError), and a world-readable
    key or 16 bytes of one repeated letter were accepted without a word."""
    with pytest.raises(ValueError, match="not a regular file"):
        load_key(Path("/dev/zero"))
    path = tmp_path / "policy.key"
    path.write_bytes(b"a" * 16)
    path.chmod(0o600)
    with pytest.raises(ValueError, match="1 distinct bytes"):
        load_key(path)
    path.write_bytes(os.urandom(8192))
    with pytest.raises(ValueError, match="8192 bytes; it holds at most 4096"):
        load_key(path)
    path.write_bytes(b"0123456789abcdef0123")
    path.chmod(0o644)
    with pytest.raises(ValueError, match="readable by others .mode 0644.; chmod 600"):
        load_key(path)


def test_slot_swaps_forward_only_and_counts_decisions_per_version() -> None:
    slot = PolicySlot(1, lambda obs: obs + 1)
    assert slot.decide(lambda p: p(10)) == (11, 1)
    assert slot.swap(2, lambda obs: obs * 2) is True
    assert slot.swap(2, lambda obs: obs * 3) is False  # a re-sent push keeps the running one
    assert slot.decide(lambda p: p(10)) == (20, 2)
    with pytest.raises(PolicyRejected, match="older than the running 2") as info:
        slot.swap(1, lambda obs: obs)
    assert info.value.reason == "stale-version"
    assert dict(slot.decisions) == {1: 1, 2: 1}


def test_a_swap_during_a_decision_takes_effect_at_the_next_one() -> None:
    slot: PolicySlot[str] = PolicySlot(1, "old")
    inside, release = threading.Event(), threading.Event()

    def act(policy: str) -> str:
        inside.set()
        release.wait(5)
        return policy

    result: list[tuple[str, int]] = []
    worker = threading.Thread(target=lambda: result.append(slot.decide(act)))
    worker.start()
    assert inside.wait(5)
    slot.swap(2, "new")
    release.set()
    worker.join(5)
    assert result == [("old", 1)]
    assert slot.decide(lambda p: p) == ("new", 2)


def test_acks_round_trip_and_bad_acks_are_refused() -> None:
    ok = PolicyAck(3, 5, 5, digest="00ff00ff00ff00ff")
    refused = PolicyAck(4, 4, 5, reason="bad-signature", digest="1234")
    assert decode_ack(encode_ack(ok)) == ok and ok.accepted
    assert decode_ack(encode_ack(refused)) == refused and not refused.accepted
    for bad in (b"{", b"[]", b'{"vehicle":1}',
                b'{"vehicle":1,"running":1,"pushed":1,"reason":null}',
                b'{"vehicle":-1,"running":1,"pushed":1,"reason":null,"digest":""}',
                b'{"vehicle":1,"running":true,"pushed":1,"reason":null,"digest":""}',
                b'{"vehicle":1,"running":1,"pushed":1,"reason":7,"digest":""}',
                b'{"vehicle":1,"running":1,"pushed":1,"reason":null,"digest":7}'):
        with pytest.raises(ValueError, match="policy ack"):
            decode_ack(bad)
