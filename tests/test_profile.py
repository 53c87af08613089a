"""Profiles: hand-checked blocks, published totals, the shipped JSON and `swarmctl profile`."""

from __future__ import annotations

import json

import pytest

import policies.profile as profile_mod
from policies.profile import PUBLISHED, ModelProfile, load_profile, measure_profile
from swarmctl.cli import main

SHIPPED = [("alexnet", 224), ("vgg16", 224), ("yolov5s", 640), ("yolov5s", 320)]


@pytest.mark.parametrize(("model", "size"), sorted(PUBLISHED))
def test_totals_within_one_percent_of_the_published(model: str, size: int) -> None:
    prof = measure_profile(model, size)
    published = PUBLISHED[model, size]
    ours = prof.total_flops / 2 if published.unit == "MAC" else prof.total_flops
    assert ours == pytest.approx(published.compute, rel=0.01)
    assert prof.total_flops == pytest.approx(published.flops, rel=0.01)
    assert prof.total_params == pytest.approx(published.params, rel=0.01)


def test_alexnet_first_block_by_hand() -> None:
    conv1 = measure_profile("alexnet", 224).blocks[0]
    out = 64 * 55 * 55  # (224 + 2*2 - 11) // 4 + 1 = 55
    assert conv1.flops == 2 * out * 3 * 11 * 11
    assert conv1.params == 64 * 3 * 11 * 11 + 64
    assert conv1.param_bytes == 4 * conv1.params
    assert conv1.out_bytes == conv1.cut_bytes == 4 * out
    assert conv1.activation_bytes == 4 * (3 * 224 * 224 + out)


def test_yolo_cut_bytes_count_the_skip_tensors() -> None:
    prof = measure_profile("yolov5s", 320)
    after_p4 = prof.blocks[5]  # 5.conv: 256x20x20 out; 4.c3 (128x40x40) waits for concat 16
    assert after_p4.out_bytes == 4 * 256 * 20 * 20
    assert after_p4.cut_bytes == 4 * (256 * 20 * 20 + 128 * 40 * 40)
    after_up = prof.blocks[15]  # cut 16 carries 4.c3, 10.conv, 14.conv and 15.upsample
    assert after_up.cut_bytes == 4 * (128 * 40 * 40 + 256 * 10 * 10 + 128 * 20 * 20
                                      + 128 * 40 * 40)
    assert prof.cut_bytes_at(0) == prof.input_bytes == 4 * 3 * 320 * 320
    assert prof.cut_bytes_at(prof.num_blocks) == 4 * 6300 * 85


def test_meta_profile_equals_one_on_real_tensors() -> None:
    assert measure_profile("yolov5s", 128, device="cpu") == measure_profile("yolov5s", 128)


@pytest.mark.parametrize(("model", "size"), SHIPPED)
def test_shipped_profile_matches_a_fresh_measurement(model: str, size: int) -> None:
    assert load_profile(model, size) == measure_profile(model, size)


def test_profile_json_round_trip() -> None:
    prof = measure_profile("alexnet", 224)
    assert ModelProfile.from_json(prof.to_json()) == prof


def test_cli_json_schema(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["profile", "yolov5s", "--input", "320", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {"model", "input", "total_flops", "total_params", "blocks"} <= set(data)
    assert (data["model"], data["input"]) == ("yolov5s", 320)
    assert len(data["blocks"]) == 25
    assert {"name", "flops", "params", "out_bytes", "cut_bytes"} <= set(data["blocks"][0])
    assert data["total_flops"] == sum(b["flops"] for b in data["blocks"]) == 4_108_390_400
    assert data["total_params"] == 7_235_389


def test_cli_table_plot_and_write(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(profile_mod, "PROFILE_DIR", tmp_path)
    png = tmp_path / "alexnet.png"
    assert main(["profile", "alexnet", "--plot", str(png), "--write"]) == 0
    out = capsys.readouterr().out
    assert "fc8" in out and "0.714 GMAC" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    written = ModelProfile.from_json((tmp_path / "alexnet-224.json").read_text())
    assert written == measure_profile("alexnet", 224)


@pytest.mark.parametrize(("argv", "message"), [
    (["profile", "resnet50"], "unknown model 'resnet50'"),
    (["profile", "yolov5s", "--input", "100"], "multiple of 32"),
])
def test_cli_bad_input_exits_2(argv: list[str], message: str, capsys) -> None:
    assert main(argv) == 2
    assert message in capsys.readouterr().err
