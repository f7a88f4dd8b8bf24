"""The still-jug screen (fluidmanip.experiments.still, benchmarks/still_jug.py): neighbour counts and escape shares
of known arrangements, an oracle that rolls out the truth scores exactly the truth, and the benchmark prints,
writes and refuses bad input in one line."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from fluidmanip.data.episodes import EpisodeFile
from fluidmanip.experiments.still import container_stats, neighbour_count, still_rollout
from fluidmanip.simulator import GraphSettings, LearnedSimulator
from learned_fixtures import truth_oracle

BOX = np.array([[0.0, 0.0, 0.0], [0.1, 0.1, 0.1]])  # body-frame vertices spanning the box


def test_neighbour_counts_of_a_line_and_the_box_splits_inside_from_out():
    g = np.arange(5) * 0.01
    lattice = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    line = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.02, 0.0, 0.0]])
    assert neighbour_count(line, 0.011) == pytest.approx(4 / 3)  # the middle has two, the ends one each
    assert neighbour_count(line, 0.009) == 0.0 and neighbour_count(line, 0.021) == pytest.approx(2.0)
    x = lattice + 0.03  # 0.03 .. 0.07: inside the box
    x[:25] += [0.0, 0.0, 0.2]  # one layer lifted out of it
    pose = np.array([0, 0, 0, 0, 0, 0, 1.0])
    s = container_stats(x, pose, BOX, 0.015)
    assert s["outside"] == pytest.approx(25 / 125)
    moved = container_stats(x + [1.0, 2.0, 3.0], np.array([1.0, 2.0, 3.0, 0, 0, 0, 1.0]), BOX, 0.015)
    assert moved["outside"] == pytest.approx(s["outside"]) and moved["height"] == pytest.approx(s["height"])


def test_an_oracle_rollout_scores_the_truth(tiny_dataset):
    from fluidmanip.graph.build import HISTORY

    with EpisodeFile(tiny_dataset) as ef:
        ep = ef.load(0)
        gravity = tuple(float(c) for c in np.asarray(ef.meta["gravity"]) * ef.meta["dt"] ** 2)
    sim = LearnedSimulator(truth_oracle(ep.positions, HISTORY, gravity), GraphSettings(0.009, 0.004, gravity=gravity))
    sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects],
                   [o.plane for o in ep.objects])
    kin = [k for k, o in enumerate(ep.objects) if o.kinematic][0]
    rows = still_rollout(sim, ep.positions, ep.poses, kin, ep.mesh_of(kin)[0], 20, [5, 12, 19], 0.009)
    assert [r["frame"] for r in rows] == [5, 12, 19]
    for r in rows:
        for k in ("neighbours", "outside", "height"):
            assert r["model"][k] == pytest.approx(r["truth"][k], abs=1e-4)
    with pytest.raises(ValueError, match="frames to report must lie in 0 .. 19"):
        still_rollout(sim, ep.positions, ep.poses, kin, ep.mesh_of(kin)[0], 20, [20], 0.009)
    with pytest.raises(ValueError, match="fewer than the 99 asked for"):
        still_rollout(sim, ep.positions, ep.poses, kin, ep.mesh_of(kin)[0], 99, [5], 0.009)


def test_the_benchmark_prints_and_writes_the_table(tiny_dataset, tmp_path, capsys):
    import importlib.util

    spec = importlib.util.spec_from_file_location("still_bench", Path(__file__).resolve().parents[2] / "benchmarks" / "still_jug.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    ckpt = Path(__file__).resolve().parents[2] / "fluidmanip" / "assets" / "demo_model.pt"
    with EpisodeFile(tiny_dataset) as ef:
        kin = [o.name for o in ef.load(0).objects if o.kinematic][0]
    args = [str(ckpt), str(tiny_dataset), "--episodes", "0", "--frames", "10", "--at", "6,9", "--container", kin]
    assert bench.main(args + ["--out", str(tmp_path / "s.json")]) == 0
    out = capsys.readouterr().out
    assert out.count("| 00000 |") == 2 and "| 00000 | 9 |" in out
    rows = json.loads((tmp_path / "s.json").read_text())["rows"]
    assert [r["frame"] for r in rows] == [6, 9] and set(rows[0]["model"]) == {"neighbours", "outside", "height"}
    assert bench.main(args[:2] + ["--episodes", "7", "--container", kin]) == 2
    assert "out of range" in capsys.readouterr().err
    assert bench.main(args[:2] + ["--container", "nothing"]) == 2
    assert "has no object 'nothing'" in capsys.readouterr().err
    assert bench.main(args[:2] + ["--at", "a"]) == 2
    assert "comma-separated integers" in capsys.readouterr().err
    assert bench.main(args[:2] + ["--frames", "10", "--at", "10", "--container", kin]) == 2
    assert "frames to report must lie in 0 .. 9" in capsys.readouterr().err
