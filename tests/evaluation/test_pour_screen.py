"""The pour screen (benchmarks/pour_screen.py): an oracle that rolls out the truth scores no gap at all, and the
benchmark prints, writes, switches the memory's pair weighting and refuses bad input in one line."""

import importlib.util
import json
from pathlib import Path

import pytest

from fluidmanip.data.episodes import EpisodeFile
from fluidmanip.simulator import GraphSettings, LearnedSimulator
from learned_fixtures import truth_oracle

ROOT = Path(__file__).resolve().parents[2]


def _bench():
    spec = importlib.util.spec_from_file_location("pour_screen", ROOT / "benchmarks" / "pour_screen.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def test_an_oracle_scores_no_gap(tiny_dataset):
    import numpy as np

    from fluidmanip.graph.build import HISTORY

    with EpisodeFile(tiny_dataset) as ef:
        ep = ef.load(0)
        gravity = tuple(float(c) for c in np.asarray(ef.meta["gravity"]) * ef.meta["dt"] ** 2)
    sim = LearnedSimulator(truth_oracle(ep.positions, HISTORY, gravity), GraphSettings(0.009, 0.004, gravity=gravity))
    sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects],
                   [o.plane for o in ep.objects])
    kin = [k for k, o in enumerate(ep.objects) if o.kinematic][0]
    row = _bench().screen_episode(sim, ep, 20, kin, kin, 0.009)
    assert row["chamfer_mm"] == pytest.approx(0.0, abs=1e-3) and row["poured_gap"] == pytest.approx(0.0, abs=1e-6)
    assert row["density_gap"] == pytest.approx(0.0, abs=1e-6)
    assert row["received"][0] == pytest.approx(row["received"][1])
    assert set(row["poured"]) == {"19"}  # the report frames beyond the episode are left out
    assert row["motion_mm"] == {}
    with pytest.raises(ValueError, match="fewer than the 999 asked for"):
        _bench().screen_episode(sim, ep, 999, kin, None, 0.009)


def test_the_benchmark_prints_writes_and_refuses_bad_input(tiny_dataset, tmp_path, capsys):
    bench = _bench()
    ckpt = ROOT / "fluidmanip" / "assets" / "demo_model.pt"
    with EpisodeFile(tiny_dataset) as ef:
        kin = [o.name for o in ef.load(0).objects if o.kinematic][0]
    args = [str(ckpt), str(tiny_dataset), "--episodes", "0", "--frames", "10", "--container", kin]
    assert bench.main(args + ["--out", str(tmp_path / "s.json"), "--receiver", "nothing"]) == 0
    out = capsys.readouterr().out
    assert out.count("| 00000 |") == 1 and "10 frames, raw" in out
    rows = json.loads((tmp_path / "s.json").read_text())["rows"]
    assert rows[0]["frames"] == 10 and "received" not in rows[0] and rows[0]["chamfer_mm"] >= 0
    assert "motion in the container at 60, 90 (mm/frame)" in out
    assert bench.main(args + ["--memory-smooth", "on"]) == 0  # the demo model has no memory: nothing to switch
    capsys.readouterr()
    assert bench.main(args[:2] + ["--episodes", "7", "--container", kin]) == 2
    assert "out of range" in capsys.readouterr().err
    assert bench.main(args[:2] + ["--container", "nothing"]) == 2
    assert "has no object 'nothing'" in capsys.readouterr().err
    assert bench.main(args[:2] + ["--episodes", "a"]) == 2
    assert "comma-separated integers" in capsys.readouterr().err
    assert bench.main([str(tmp_path / "none.pt"), str(tiny_dataset)]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_motion_in_the_container_is_relative_to_its_walls():
    import numpy as np

    from fluidmanip.evaluation.metrics import motion_in_container
    from fluidmanip.geometry import pose

    rng = np.random.default_rng(0)
    verts = np.array([[-0.1, -0.1, 0.0], [0.1, 0.1, 0.2]])
    body = rng.uniform([-0.05, -0.05, 0.05], [0.05, 0.05, 0.15], (50, 3))
    half = np.sin(0.1), np.cos(0.1)  # a tilt of 0.2 rad about x per frame, and a shift
    poses = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], [0.3, 0.1, 0.2, half[0], 0.0, 0.0, half[1]]])
    carried = np.stack([pose.apply(poses[0], body), pose.apply(poses[1], body)])
    assert motion_in_container(carried, poses, verts, 1) == pytest.approx(0.0, abs=1e-12)
    slid = np.stack([pose.apply(poses[0], body), pose.apply(poses[1], body + [0.003, 0.004, 0.0])])
    assert motion_in_container(slid, poses, verts, 1) == pytest.approx(0.005)
    outside = np.stack([carried[0], carried[1] + 5.0])
    assert np.isnan(motion_in_container(outside, poses, verts, 1))
    with pytest.raises(ValueError, match="frame must be in 1..1"):
        motion_in_container(carried, poses, verts, 0)
