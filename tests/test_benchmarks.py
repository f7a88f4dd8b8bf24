"""The benchmark scripts the README documents, run with reduced sizes."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def script(name, *args):
    env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE", PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / name), *map(str, args)], capture_output=True, text=True,
                       env=env, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    return r


@pytest.mark.slow
def test_train_step_benchmark(tiny_dataset, tmp_path):
    out = tmp_path / "ts.json"
    r = script("train_step.py", tiny_dataset, "--steps", "2", "--sizes", "1x8", "--out", out, "--set", "pushforward=1", "--before")
    rows = json.loads(out.read_text())["rows"]
    assert [row["code"] for row in rows] == ["before", "after"]
    for row in rows:
        assert row["windows_per_s"] > 0 and abs(sum(row["share"].values()) - 1.0) < 0.01
        assert row["pushforward"] == 1
    assert "windows/s" in r.stdout and "before" in r.stdout


@pytest.mark.slow
def test_recipe_ablation_script(tiny_dataset, tmp_path):
    from fluidmanip.training.train import train
    from learned_fixtures import small_config

    a = train(small_config(tiny_dataset, tmp_path / "a", steps=2), progress=False)
    b = train(small_config(tiny_dataset, tmp_path / "b", steps=2, invariant_features=True, gravity_given=True), progress=False)
    script("recipe_ablation.py", f"plain={a.checkpoint}", f"physics={b.checkpoint}", "--sets", "Rotation", "--episodes", "1",
           "--frames", "14", "--data-dir", tmp_path / "sets", "--out", tmp_path / "abl")
    rows = json.loads((tmp_path / "abl" / "ablation.json").read_text())
    assert [r["name"] for r in rows] == ["plain", "physics"]
    assert rows[1]["differs"] == {"invariant_features": True, "gravity_given": True}
    md = (tmp_path / "abl" / "ablation.md").read_text()
    assert "frames until 10 mm" in md and md.count("| Rotation |") == 2
    assert "Rotation" in rows[0]["sets"] and "free_fall" in rows[0]
    assert "| physics |" in (tmp_path / "abl" / "ablation.md").read_text()
    # Rows of separate runs join into one table, options compared with the first row of the first file.
    (tmp_path / "one.json").write_text(json.dumps(rows[1:]))
    (tmp_path / "two.json").write_text(json.dumps(rows[:1]))
    script("recipe_ablation.py", "--merge", tmp_path / "one.json", tmp_path / "two.json", "--out", tmp_path / "joined")
    joined = json.loads((tmp_path / "joined" / "ablation.json").read_text())
    assert [r["name"] for r in joined] == ["physics", "plain"]
    assert joined[0]["differs"] == {} and joined[1]["differs"] == {"invariant_features": False, "gravity_given": False}


@pytest.mark.slow
@pytest.mark.parametrize("flag", ["--skip-validation"])
def test_groundtruth_speed_benchmark(tmp_path, flag):
    out = tmp_path / "gt.json"
    r = script("groundtruth.py", flag, "--frames", "3", "--sizes", "0.012", "--out", out)
    rows = json.loads(out.read_text())["rows"]
    assert rows[0]["ms_per_frame"] > 0 and "ms/frame" in r.stdout


@pytest.mark.slow
def test_groundtruth_probe_compares_solver_settings(tmp_path):
    out = tmp_path / "probe.json"
    r = script("groundtruth.py", "--probe", "xsph=0.05,ccd=false", "--probe-out", out)
    rows = json.loads(out.read_text())["rows"]
    assert [row["setting"] for row in rows] == ["xsph=0.05,ccd=false"]
    for row in rows:
        assert 0.5 < row["Cv"] < 1.1 and row["orifice_seconds"] > 0
        assert all(row[k] > 0 for k in ("jitter_walls", "jitter_surface", "jitter_bulk"))
    assert "rest jitter" in r.stdout
    def bad(setting):
        return subprocess.run([sys.executable, str(ROOT / "benchmarks" / "groundtruth.py"), "--probe", setting,
                               "--probe-out", tmp_path / "x.json"], capture_output=True, text=True, cwd=ROOT,
                              env=dict(os.environ, PYTHONPATH=str(ROOT)))

    r = bad("substeps=8,gravity=1")
    assert r.returncode != 0 and "gravity is a" in r.stderr and "Traceback" not in r.stderr
    r = bad("substep=8")
    assert r.returncode != 0 and "'substep=8' is not FIELD=VALUE" in r.stderr and not (tmp_path / "x.json").exists()


@pytest.mark.slow
def test_groundtruth_orifice_resolution_writes_a_row_per_hole(tmp_path):
    out = tmp_path / "res.json"
    r = script("groundtruth.py", "--orifice-resolution", "3", "--resolution-out", out)
    rows = json.loads(out.read_text())["rows"]
    assert [(row["hole_spacings"], row["tank_spacings"]) for row in rows] == [(3, 24)]
    assert 0.5 < rows[0]["Cv"] < 1.1 and 0.1 < rows[0]["Cd"] < 1.0
    assert "hole" in r.stdout and "Cd" in r.stdout
    bad = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "groundtruth.py"), "--orifice-resolution", "0",
                          "--resolution-out", tmp_path / "x.json"], capture_output=True, text=True, cwd=ROOT,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert bad.returncode != 0 and "whole spacings >= 1" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "x.json").exists()


@pytest.mark.slow
def test_one_step_error_script(tiny_dataset, tmp_path):
    import numpy as np

    from fluidmanip.data.episodes import EpisodeFile
    from fluidmanip.training.train import train
    from learned_fixtures import small_config

    ck = train(small_config(tiny_dataset, tmp_path / "m", steps=2, invariant_features=True, gravity_given=True),
               progress=False).checkpoint
    out = tmp_path / "one.json"
    r = script("one_step_error.py", ck, tiny_dataset, "--every", "10", "--out", out)
    rows = json.loads(out.read_text())["rows"]
    with EpisodeFile(tiny_dataset) as ef:
        x = ef.load(0).positions.astype(np.float64)
        g = np.asarray(ef.meta["gravity"]) * float(ef.meta["dt"]) ** 2  # m / frame^2
    assert [row["frame"] for row in rows] == list(range(5, len(x) - 1, 10))
    for row in rows:
        t = row["frame"]
        need = x[t + 1] - 2 * x[t] + x[t - 1] - g  # what the network must add to the given gravity
        assert np.isclose(row["mean_target"], 1e3 * np.linalg.norm(need.mean(0)), rtol=1e-3, atol=1e-6)
        assert row["wall_share"] > 0.0  # the sloshing box holds the liquid against its walls
    assert "| frame |" in r.stdout


@pytest.mark.slow
def test_model_table_script(tiny_dataset, tmp_path):
    from fluidmanip.training.train import train
    from learned_fixtures import small_config

    ck = train(small_config(tiny_dataset, tmp_path / "m", steps=2, invariant_features=True, gravity_given=True),
               progress=False).checkpoint
    r = script("model_table.py", ck, "--sets", "Rotation", "--episodes", "1", "--frames", "14",
               "--data-dir", tmp_path / "sets", "--out", tmp_path / "tab")
    result = json.loads((tmp_path / "tab" / "table.json").read_text())
    assert result["projection_offset_m"] > 0 and result["steps"] == 2
    cells = result["sets"]["Rotation"]
    assert set(cells) == {"raw", "projected"}
    for c in cells.values():
        assert c["frames"] == 14 and c["episodes"] == 1
        assert c["ratio_to_carried"] == pytest.approx(c["carried_chamfer_mm"] / c["chamfer_mm"])
        assert c["meets"]["chamfer_mm"] == (c["chamfer_mm"] <= 8.0) and c["meets"]["leaks"] == (c["leaks"] <= 0.01)
    # The two modes are separate rollouts: the projection moves crossing particles, so the files differ.
    assert cells["raw"]["chamfer_mm"] != cells["projected"]["chamfer_mm"]
    assert "| Rotation | raw |" in r.stdout and "| Rotation | projected |" in r.stdout
    # --offset sets the projected mode's offset in spacings; --modes rolls out only the modes named.
    script("model_table.py", ck, "--sets", "Rotation", "--episodes", "1", "--frames", "14", "--data-dir", tmp_path / "sets",
           "--out", tmp_path / "tab2", "--offset", "0.1", "--modes", "projected")
    only = json.loads((tmp_path / "tab2" / "table.json").read_text())
    assert only["projection_offset_m"] == pytest.approx(0.1 * 0.006) and set(only["sets"]["Rotation"]) == {"projected"}
    assert not (tmp_path / "tab2" / "rollouts" / "raw-Rotation.h5").exists()
