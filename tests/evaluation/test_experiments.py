"""Smoke runs of the failure-case experiments with a tiny model and short episodes."""

import json

import pytest

from fluidmanip import cli
from fluidmanip.training.train_config import TrainConfig
from fluidmanip.training.train import train


@pytest.mark.slow
def test_cement_mixer_and_tunnelling_commands(tiny_dataset, tmp_path):
    ck = train(TrainConfig(train=(str(tiny_dataset),), out=str(tmp_path / "m"), latent=8, processor_steps=1, steps=2,
                           stats_samples=2, valid_every=0), progress=False).checkpoint
    assert cli.main(["experiment", "cement-mixer", "--checkpoints", f"tiny={ck}", "--out", str(tmp_path / "cm"),
                     "--episodes", "1", "--frames", "10"]) == 0
    res = json.loads((tmp_path / "cm" / "cement_mixer.json").read_text())
    assert set(res) == {"ground truth", "drum", "tiny", "static", "carried", "ballistic", "chaos_floor"}
    assert len(res["drum"]["curve"]) == 9 and res["static"]["kind"] == "trivial" and res["tiny"]["kind"] == "learned"
    assert abs(res["static"]["curve"][-1]) < 1e-9 and res["chaos_floor"]["kind"] == "floor"  # past the copied frames
    assert abs(res["drum"]["curve"][-1]) > 0.01  # the drum is spinning up
    assert res["ground truth"]["rms_gap_to_ground_truth_rad_s"] == 0.0 and len(res["tiny"]["episodes_rad_s"]) == 1
    assert res["tiny"]["drum_rad_s"] == [res["drum"]["curve"][-1]]
    assert cli.main(["experiment", "tunnelling", "--checkpoints", f"tiny={ck}", "--out", str(tmp_path / "tn"),
                     "--episodes", "1", "--frames", "10", "--speeds", "1", "4"]) == 0
    res = json.loads((tmp_path / "tn" / "tunnelling.json").read_text())
    assert set(res) == {"ground truth", "tiny", "tiny + projection", "static", "carried", "ballistic"}
    assert set(res["tiny"]) == {"1.0", "4.0"} and res["carried"]["4.0"]["kind"] == "trivial"
    assert set(res["tiny"]["4.0"]) == {"crossings", "crossed", "wall_leaks", "floor_leaks", "leaks", "step_crossings",
                                        "step_inside", "step_below_floor", "kind"}
    assert res["ground truth"]["4.0"]["step_crossings"] == 0.0 and res["tiny + projection"]["4.0"]["step_crossings"] == 0.0
    assert "kind" not in res["ground truth"]["4.0"]
    for who in res.values():
        for r in who.values():
            assert r["crossings"] <= r["crossed"] + 1e-12 and r["leaks"] <= r["wall_leaks"] + r["floor_leaks"] + 1e-12
    assert (tmp_path / "tn" / "tunnelling_crossings.png").exists() and (tmp_path / "tn" / "tunnelling_leaks.png").exists()


@pytest.mark.slow
def test_two_jugs_alone_and_together(tiny_dataset, tmp_path):
    ck = train(TrainConfig(train=(str(tiny_dataset),), out=str(tmp_path / "m"), latent=8, processor_steps=1, steps=2,
                           stats_samples=2, valid_every=0), progress=False).checkpoint
    assert cli.main(["experiment", "two-jugs", "--checkpoints", f"tiny={ck}", "--out", str(tmp_path / "tj"),
                     "--frames", "10"]) == 0
    res = json.loads((tmp_path / "tj" / "two_jugs.json").read_text())
    assert set(res) == {"together", "jug_a alone", "jug_b alone"}
    assert res["together"]["particles"] == res["jug_a alone"]["particles"] + res["jug_b alone"]["particles"]
    assert set(res["together"]["references"]) == {"static", "carried", "ballistic", "chaos_floor"}
    assert res["together"]["references"]["carried"]["kind"] == "trivial"
    assert (tmp_path / "tj" / "two_jugs_solo.png").stat().st_size > 5000 and (tmp_path / "tj" / "two_jugs.mp4").exists()
