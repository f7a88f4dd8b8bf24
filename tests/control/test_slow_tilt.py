"""benchmarks/slow_tilt.py: the learned model replayed under a recorded jug motion keeps a standing jug's liquid
in the jug for a few frames, and the benchmark refuses bad input in one line."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _bench():
    spec = importlib.util.spec_from_file_location("slow_tilt", ROOT / "benchmarks" / "slow_tilt.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


@pytest.mark.slow
def test_a_standing_jug_keeps_its_liquid_and_bad_input_is_refused(tmp_path, capsys):
    from fluidmanip.control.pour import pour_scene
    from fluidmanip.graph.build import HISTORY
    from fluidmanip.scenes.scene_config import build_scene

    cfg, _ = pour_scene(0, 8 + HISTORY + 1)
    scene = build_scene(cfg, 0.006, 0.003)
    jug = scene.poses[0, scene.index("jug")]
    run = tmp_path / "run"
    run.mkdir()
    (run / "report.json").write_text(json.dumps({"target": 0.3, "scene_seed": 0}))
    np.savez(run / "controls.npz", jug_poses=np.repeat(jug[None], 8, 0), fill_ground_truth=np.zeros(8))
    ckpt = ROOT / "fluidmanip" / "assets" / "demo_model.pt"
    bench = _bench()
    assert bench.main([str(ckpt), str(run), "--at", "0,7", "--out", str(tmp_path / "s.json")]) == 0
    rows = json.loads((tmp_path / "s.json").read_text())["rows"]
    assert [r["frame"] for r in rows] == [0, 7]
    assert rows[0]["in_jug"] == pytest.approx(1.0) and rows[0]["in_cup"] == 0.0
    assert rows[1]["in_jug"] > 0.98 and rows[1]["elsewhere"] < 0.02  # 7 frames of a standing jug
    assert "| 7 |" in capsys.readouterr().out
    assert bench.main([str(ckpt), str(run), "--at", "0,7", "--paths", "--out", str(tmp_path / "p.json")]) == 0
    paths = json.loads((tmp_path / "p.json").read_text())["paths"]
    assert paths["frame"] == 7 and paths["left"] <= 0.02 * 1000 and 0.0 <= paths["in_solid"] < 0.05
    assert "passed through its solid" in capsys.readouterr().out
    assert bench.main([str(ckpt), str(run), "--at", "0,9"]) == 2
    assert "must lie in 0 .. 7" in capsys.readouterr().err
    assert bench.main([str(ckpt), str(tmp_path / "nothing")]) == 2
    assert "control pour" in capsys.readouterr().err


def test_leak_paths_tell_liquid_through_the_wall_from_liquid_over_the_rim():
    """Three particles in an open box (cavity 92 mm wide and 100 mm deep, walls and bottom 4 mm): one climbs out over
    the rim, one passes through the side wall (inside its solid for a frame), one stays."""
    from fluidmanip.geometry import pose
    from fluidmanip.groundtruth.validation import open_box

    jug = open_box((0.092, 0.092, 0.1), 0.004)
    x = np.zeros((4, 3, 3))
    x[:, 0] = [[0.046, 0.046, 0.05], [0.046, 0.046, 0.09], [0.046, 0.046, 0.11], [0.046, 0.12, 0.12]]  # over the rim
    x[:, 1] = [[0.08, 0.046, 0.03], [0.094, 0.046, 0.03], [0.10, 0.046, 0.03], [0.11, 0.046, 0.03]]  # through the wall
    x[:, 2] = [0.046, 0.046, 0.02]
    poses = np.repeat(pose.make_pose([0, 0, 0])[None], 4, 0)
    p = _bench().leak_paths(x, poses, jug.vertices, jug.faces, 3)
    assert p["left"] == 2 and p["through_solid"] == pytest.approx(0.5)
    assert p["in_solid"] == 0.0
    np.testing.assert_allclose(p["exit_height_mm"], [38.0, 70.0, 102.0], atol=1e-6)  # 30 and 110 mm
    assert _bench().leak_paths(x, poses, jug.vertices, jug.faces, 1)["in_solid"] == pytest.approx(1 / 3)
