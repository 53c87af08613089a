"""torch's process-wide settings: set for a block, put back after it, even when it raises."""

from __future__ import annotations

import pytest
import torch

from policies.torch_state import TorchState, torch_settings


def test_a_block_that_raises_leaves_threads_determinism_and_rng_as_they_were() -> None:
    threads = torch.get_num_threads()
    other = 1 if threads > 1 else 2
    before = TorchState.capture()
    expected_draw = torch.rand(3)
    torch.set_rng_state(before.rng)
    with pytest.raises(RuntimeError, match="inside"), torch_settings(
            threads=other, deterministic=True, seed=123):
        assert torch.get_num_threads() == other
        assert torch.are_deterministic_algorithms_enabled()
        torch.rand(5)
        raise RuntimeError("inside")
    assert before.settings_changed(TorchState.capture()) == []
    assert torch.equal(torch.rand(3), expected_draw)  # the RNG continues where it was


def test_the_seed_is_the_blocks_own_and_zero_threads_means_leave_as_is() -> None:
    threads = torch.get_num_threads()
    with torch_settings(seed=7, threads=0):
        assert torch.get_num_threads() == threads
        first = torch.rand(4)
    with torch_settings(seed=7):
        assert torch.equal(torch.rand(4), first)


def test_a_changed_setting_is_named() -> None:
    before = TorchState.capture()
    with torch_settings(deterministic=not before.deterministic):
        changed = before.settings_changed(TorchState.capture())
    assert changed == [f"deterministic: {before.deterministic} -> {not before.deterministic}"]
