"""Every documented command, run as a user would, at reduced sizes."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fluidmanip.demo import DEMO_CHECKPOINT

ENV = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")


def cli(*args, check=True):
    r = subprocess.run([sys.executable, "-m", "fluidmanip.cli", *map(str, args)], capture_output=True, text=True, env=ENV)
    if check:
        assert r.returncode == 0, r.stderr[-3000:]
    return r


@pytest.mark.slow
def test_generate_inspect_render(tmp_path):
    out = tmp_path / "rotation-test.h5"
    r = cli("generate", "--scene", "rotation", "--episodes", "2", "--seed", "1", "--out", out, "--frames", "12", "--workers", "2", "--quiet")
    assert json.loads(r.stdout.strip().splitlines()[-1])["complete"]
    r = cli("inspect", out)
    assert "valid            yes" in r.stdout and "episodes         2" in r.stdout
    r = cli("render", out, "--episode", "1", "--video", "--out", tmp_path / "render-out", "--stride", "3")
    pngs, mp4s = list((tmp_path / "render-out").glob("*.png")), list((tmp_path / "render-out").glob("*.mp4"))
    assert len(pngs) == 1 and len(mp4s) == 1 and mp4s[0].stat().st_size > 1000


@pytest.mark.slow
def test_listings():
    assert "teapot" in cli("meshes").stdout
    scenes = cli("scenes").stdout
    for name in ("translation", "rotation", "fullbody", "stirring", "cement_mixer"):
        assert name in scenes


def test_scene_listing_in_process(capsys, tmp_path, monkeypatch):
    """The fast loop's listing and unknown-scene checks, run in this process (the meshes listing loads every mesh)."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("FLUIDMANIP_DEBUG", raising=False)  # a traceback instead of the line otherwise
    from fluidmanip.cli import main

    assert main(["scenes"]) == 0
    scenes = capsys.readouterr().out
    for name in ("translation", "rotation", "fullbody", "stirring", "scooping", "teapot", "cement_mixer", "two_jugs"):
        assert name in scenes

    # An unknown family is one line naming it, exit status 2, and nothing written.
    assert main(["generate", "--scene", "nonsense", "--out", "never.h5"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "unknown scene 'nonsense'" in err and err.count("\n") == 1, err
    assert not Path("never.h5").exists()


@pytest.mark.parametrize("args, message", [
    pytest.param(["generate", "--scene", "nonsense", "--out", "x.h5"], "unknown scene 'nonsense'",
                 marks=pytest.mark.slow),  # ~4 s: loads the scene catalog (checked in-process below)
    (["generate", "--scene", "missing.yaml", "--out", "x.h5"], "does not exist"),
    (["inspect", "missing.h5"], "does not exist"),
    pytest.param(["rollout", "--checkpoint", "none.pt", "--data", "x.h5", "--out", "y.h5"], "does not exist",
                 marks=pytest.mark.slow),  # ~12 s: the rollout command imports the whole learned stack first
    (["train", "--config", "none.yaml"], "does not exist"),
])
def test_bad_input_gives_one_clear_line(tmp_path, args, message):
    r = subprocess.run([sys.executable, "-m", "fluidmanip.cli", *args], capture_output=True, text=True, env=ENV, cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.startswith("error: ") and message in r.stderr and r.stderr.count("\n") == 1, r.stderr


def test_unknown_config_key_is_reported(tmp_path):
    cfg = tmp_path / "t.yaml"
    cfg.write_text("train: [a.h5]\nlatnet: 3\n")
    r = cli("train", "--config", cfg, check=False)
    assert r.returncode == 2 and "unknown key(s) latnet" in r.stderr


@pytest.mark.slow
def test_train_command(tiny_dataset, tmp_path):
    cfg = tmp_path / "train.yaml"
    cfg.write_text(f"train: [{tiny_dataset}]\nout: {tmp_path / 'run'}\nlatent: 16\nprocessor_steps: 2\nsteps: 3\n"
                   "stats_samples: 4\nvalid_every: 0\n")
    r = cli("train", "--config", cfg, "--quiet")
    assert Path(r.stdout.strip().splitlines()[-1]).is_file()


@pytest.mark.slow
@pytest.mark.skipif(not DEMO_CHECKPOINT.is_file(), reason="the shipped demo model is not built yet")
def test_demo_with_the_shipped_model(tmp_path):
    # 30 frames: the pour has begun (the liquid moves 46 mm), so standing still is no longer near the truth.
    r = cli("demo", "--out", tmp_path / "demo-out", "--frames", "30", "--no-video")
    report = json.loads(r.stdout[r.stdout.index("{"):])
    assert report["particles"] > 500 and 0.0 < report["chamfer_mm"] < report["references_mm"]["static"]  # bounded in test_demo_model.py
    # The learned number beside the best trivial predictor's and the chaos floor's, printed and in the report.
    assert set(report["references_mm"]) == {"static", "carried", "ballistic", "chaos_floor"}
    assert report["best_trivial"]["chamfer_mm"] == min(v for k, v in report["references_mm"].items() if k != "chaos_floor")
    assert report["chaos_floor_mm"] == report["references_mm"]["chaos_floor"]
    assert "best trivial predictor" in r.stdout and "chaos floor" in r.stdout
    assert (tmp_path / "demo-out" / "demo.png").exists() and (tmp_path / "demo-out" / "demo-chamfer.png").exists()


@pytest.mark.slow
def test_benchmark_step_command(tmp_path):
    out = tmp_path / "step.json"
    r = cli("benchmark", "step", "--models", "full,gns", "--sizes", "300", "--latent", "8", "--steps", "1", "--repeats", "1",
            "--out", out)
    rows = json.loads(out.read_text())["rows"]
    assert {r["model"] for r in rows} == {"full", "gns"} and len(rows) == 3
    assert rows[0]["ratio_to_full"] == 1.0 and rows[0]["graph_ms"] > 0
    assert "x full" in r.stdout


@pytest.mark.slow
def test_radius_study_command(tiny_dataset, tmp_path):
    cli("benchmark", "radii", tiny_dataset, "--out", tmp_path, "--episodes", "1")
    res = json.loads((tmp_path / "radii.json").read_text())
    n = res["mean_liquid_neighbours"]
    assert all(b >= a for a, b in zip(n, n[1:]))  # more neighbours at larger radii
    i = res["r_l_spacings"].index(1.5)
    assert 5 <= n[i] <= 18  # at most the 18 lattice neighbours of the bulk; a thin layer has many surface particles
    assert res["particles_in_contact"][-1] > res["particles_in_contact"][0]
    assert (tmp_path / "radii_rl.png").exists() and (tmp_path / "radii_rol.png").exists()
