"""Support against gravity (fluidmanip.experiments.support): the gain is 1 for the true accelerations, 0 for free
fall and the share for a partial support, per group; the split groups every particle once; the benchmark prints
and writes its table and refuses bad input in one line."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from fluidmanip.data.episodes import EpisodeFile
from fluidmanip.experiments.support import GROUPS, support_gains, support_split
from fluidmanip.simulator import GraphSettings, LearnedSimulator
from learned_fixtures import truth_oracle

G = np.array([0.0, 0.0, -0.0027])


def _resting(rng, T=12, N=40):
    """Particles that jitter about fixed sites (acceleration about 0, so a - g is about -g)."""
    return rng.uniform(-0.02, 0.02, (1, N, 3)) + rng.normal(scale=1e-5, size=(T, N, 3))


def _predict(x, a_minus_g):
    """Teacher-forced frames t+1 = 2 x[t] - x[t-1] + g + a_minus_g(t)."""
    p = x.copy()
    for t in range(1, len(x) - 1):
        p[t + 1] = 2 * x[t] - x[t - 1] + G + a_minus_g(t)
    return p


def test_true_free_fall_and_half_support_give_gains_1_0_and_one_half(rng):
    x = _resting(rng)
    frames = [3, 4, 5, 6]
    true = lambda t: x[t + 1] - 2 * x[t] + x[t - 1] - G  # noqa: E731
    half = np.zeros(x.shape[1], dtype=bool)
    half[::2] = True
    groups = {"even": np.repeat(half[None], len(frames), 0), "odd": np.repeat(~half[None], len(frames), 0)}
    exact = support_gains(x, _predict(x, true), groups, G, frames)
    assert all(r["gain"] == pytest.approx(1.0, abs=1e-9) and r["rms_error"] < 1e-12 for r in exact.values())
    assert exact["even"]["rms_true"] == pytest.approx(0.0027, rel=0.02) and exact["even"]["particles"] == 20
    fall = support_gains(x, _predict(x, lambda t: np.zeros_like(x[0])), groups, G, frames)
    assert all(abs(r["gain"]) < 1e-9 for r in fall.values())
    # Even particles held at half their support, odd ones at all of it.
    mixed = support_gains(x, _predict(x, lambda t: np.where(half[:, None], 0.5, 1.0) * true(t)), groups, G, frames)
    assert mixed["even"]["gain"] == pytest.approx(0.5, abs=1e-9) and mixed["odd"]["gain"] == pytest.approx(1.0, abs=1e-9)
    empty = support_gains(x, x, {"none": np.zeros((len(frames), x.shape[1]), bool)}, G, frames)
    assert np.isnan(empty["none"]["gain"]) and empty["none"]["particles"] == 0
    with pytest.raises(ValueError, match="frames must lie in 1 .. 10"):
        support_gains(x, x, groups, G, [0, 3])


def test_the_split_groups_every_particle_once_and_an_oracle_scores_1(tiny_dataset):
    with EpisodeFile(tiny_dataset) as ef:
        ep = ef.load(0)
        gravity = tuple(float(c) for c in np.asarray(ef.meta["gravity"]) * ef.meta["dt"] ** 2)
    sim = LearnedSimulator(truth_oracle(ep.positions, 6, gravity), GraphSettings(0.009, 0.004, gravity=gravity))  # a thin band: some interior
    sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects],
                   [o.plane for o in ep.objects])
    kin = [k for k, o in enumerate(ep.objects) if o.kinematic][0]
    res = support_split(sim, ep.positions, ep.poses, kin, ep.mesh_of(kin)[0], [6, 7, 8])
    assert set(res) == set(GROUPS)
    assert sum(r["particles"] for r in res.values()) == ep.positions.shape[1]
    assert res["near"]["particles"] > 0 and res["interior"]["particles"] > 0
    for r in res.values():
        if r["particles"]:
            assert r["gain"] == pytest.approx(1.0, abs=1e-4)
    with pytest.raises(ValueError, match="no full history"):
        support_split(sim, ep.positions, ep.poses, kin, ep.mesh_of(kin)[0], [2])


def test_the_benchmark_prints_and_writes_the_table(tiny_dataset, tmp_path, capsys):
    import importlib.util

    spec = importlib.util.spec_from_file_location("support_bench", Path(__file__).resolve().parents[2] / "benchmarks" / "support.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    ckpt = Path(__file__).resolve().parents[2] / "fluidmanip" / "assets" / "demo_model.pt"
    data = tiny_dataset
    assert bench.main([str(ckpt), str(data), "--episodes", "0", "--windows", "6-7,9", "--out", str(tmp_path / "s.json")]) == 0
    out = capsys.readouterr().out
    assert out.count("| 00000 |") == 2 and "| 00000 | 9-9 |" in out
    rows = json.loads((tmp_path / "s.json").read_text())["rows"]
    assert [r["frames"] for r in rows] == [[6, 7], [9, 9]] and set(rows[0]["groups"]) == set(GROUPS)
    assert bench.main([str(ckpt), str(data), "--episodes", "7"]) == 2
    assert "out of range" in capsys.readouterr().err
    assert bench.main([str(ckpt), str(data), "--windows", "a-b"]) == 2
    assert "--windows takes" in capsys.readouterr().err
    assert bench.main([str(tmp_path / "none.pt"), str(data)]) == 2
    assert "does not exist" in capsys.readouterr().err
