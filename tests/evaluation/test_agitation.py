"""Agitation (motion in the container's body frame): zero for liquid carried rigidly, the body-frame speed
otherwise, per episode of a rollout file and in the benchmark's table."""

import json

import h5py
import numpy as np
import pytest

from fluidmanip.evaluation.agitation import agitation, agitation_file
from fluidmanip.errors import DataError
from fluidmanip.geometry import pose as pose_math
from fluidmanip.rollout import ROLLOUT_FORMAT

T, N = 40, 25


def _poses():
    """A container that translates and turns about a tilted axis, frame by frame."""
    t = np.arange(T)
    q = pose_math.quat_from_axis_angle(np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8]), 0.02 * t)
    return np.concatenate([np.stack([0.004 * t, -0.001 * t, 0.0005 * t * t], 1), q], 1)


def _body_cloud(rng):
    return rng.uniform(-0.03, 0.03, (N, 3))


def test_liquid_carried_rigidly_has_no_agitation(rng):
    poses, body = _poses(), _body_cloud(rng)
    world = np.stack([pose_math.apply(p, body) for p in poses])
    np.testing.assert_allclose(agitation(world, poses), 0.0, atol=1e-12)
    assert agitation(world, np.repeat(poses[:1], T, 0)).min() > 1e-3  # seen from a still frame it moves


def test_agitation_is_the_rms_body_frame_displacement(rng):
    poses, body = _poses(), _body_cloud(rng)
    step = np.zeros((N, 3))
    step[: N // 2, 0] = 0.001  # half the particles move 1 mm / frame along the body x axis, half rest
    world = np.stack([pose_math.apply(p, body + k * step) for k, p in enumerate(poses)])
    np.testing.assert_allclose(agitation(world, poses), 0.001 * np.sqrt((N // 2) / N), rtol=1e-9)


def _rollout_file(path, rng):
    poses, body = _poses(), _body_cloud(rng)
    still = np.stack([pose_math.apply(p, body) for p in poses])
    churn = still + rng.normal(scale=0.002, size=still.shape)
    with h5py.File(path, "w") as f:
        f.attrs["format"] = ROLLOUT_FORMAT
        for name, pred in (("00000", churn), ("00001", still), ("00002", churn)):
            g = f.create_group(f"episodes/{name}")
            g["positions"], g["predicted"] = still, pred
            g["poses"] = np.stack([np.stack([pose_math.make_pose([0, 0, 0]), p]) for p in poses])  # floor, then jug
            g.attrs["object_kinematic"] = [False, True]
            g.attrs["complete"] = name != "00002"  # an episode cut short by an interrupted run: skipped
    return path


def test_a_rollout_files_episodes_compare_prediction_and_truth(tmp_path, rng):
    rows = agitation_file(_rollout_file(tmp_path / "r.h5", rng), frames=(10, 30))
    assert sorted(rows) == ["00000", "00001"]
    churn, still = rows["00000"], rows["00001"]
    assert still["predicted_mean"] == pytest.approx(0.0, abs=1e-9) and still["truth_mean"] == pytest.approx(0.0, abs=1e-9)
    # Independent noise of 2 mm per axis: a displacement of sqrt(2 * 3) * 2 mm RMS.
    assert churn["predicted_mean"] == pytest.approx(2.0 * np.sqrt(6.0), rel=0.1)
    assert set(churn["predicted"]) == {10, 30} and churn["ratio"] > 1e6


def test_a_file_that_is_not_a_rollout_file_is_refused(tmp_path, rng):
    path = _rollout_file(tmp_path / "r.h5", rng)
    with h5py.File(path, "a") as f:
        del f.attrs["format"]
    with pytest.raises(DataError, match="not a fluidmanip rollout file"):
        agitation_file(path)


def test_the_benchmark_prints_and_writes_the_table(tmp_path, rng, capsys):
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("agitation_bench", Path(__file__).resolve().parents[2] / "benchmarks" / "agitation.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    path = _rollout_file(tmp_path / "r.h5", rng)
    assert bench.main([str(path), "--out", str(tmp_path / "a.json")]) == 0
    out = capsys.readouterr().out
    assert "| r.h5 | 00000 |" in out and "| r.h5 | 00001 |" in out
    assert set(json.loads((tmp_path / "a.json").read_text())[str(path)]) == {"00000", "00001"}
    assert bench.main([str(tmp_path / "missing.h5")]) == 2
    assert "no rollout file" in capsys.readouterr().err
