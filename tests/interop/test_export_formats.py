"""Exports read back with the readers their users use (meshio, plyfile, numpy, h5py + the metadata
schema LagrangeBench reads) and compared with the source file."""

import json

import h5py
import meshio
import numpy as np
import pytest
from plyfile import PlyData

from exchange_fixtures import DT, SPACING, write_episodes, write_rollout
from fluidmanip.data.trajectories import TrajectoryFile
from fluidmanip.errors import FluidmanipError
from fluidmanip.interop import vtk as vtk_mod
from fluidmanip.interop.boundary import sample_mesh
from fluidmanip.interop.export import export
from fluidmanip.interop.frames import posed_objects


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    return write_episodes(tmp_path_factory.mktemp("src") / "eps.h5", episodes=2, frames=12, side=5)


def _truth(path, episode=0):
    with TrajectoryFile(path) as tf:
        ep = tf.episode(episode)
        return ep.positions[()], ep.poses, [posed_objects(ep, t) for t in range(ep.frames)]


def test_vtk_round_trip(source, tmp_path):
    export(source, "vtk", tmp_path / "vtk")
    pos, _, posed = _truth(source)
    d = tmp_path / "vtk" / "00000"
    p = meshio.read(d / "particles_00007.vtu")
    np.testing.assert_array_equal(p.points, pos[7])
    np.testing.assert_allclose(p.point_data["velocity"], (pos[7] - pos[6]) / DT, rtol=1e-5, atol=1e-5)
    o = meshio.read(d / "objects_00007.vtu")
    np.testing.assert_allclose(o.points, posed[7].vertices, atol=1e-12)
    np.testing.assert_array_equal(o.cells_dict["triangle"], posed[7].faces)
    np.testing.assert_array_equal(o.cell_data["object"][0], posed[7].object_index)


def test_vtk_collection_times(source, tmp_path):
    export(source, "vtk", tmp_path / "vtk", stride=3)
    entries = vtk_mod.read_pvd(tmp_path / "vtk" / "00001" / "particles.pvd")
    assert [f for _, f in entries] == [f"particles_{t:05d}.vtu" for t in (0, 3, 6, 9)]
    np.testing.assert_allclose([t for t, _ in entries], [0, 3 * DT, 6 * DT, 9 * DT], rtol=1e-12)


def test_ply_round_trip(source, tmp_path):
    export(source, "ply", tmp_path / "ply")
    pos, _, posed = _truth(source, 1)
    d = tmp_path / "ply" / "00001"
    v = PlyData.read(str(d / "particles_00004.ply"))["vertex"]
    np.testing.assert_array_equal(np.stack([v["x"], v["y"], v["z"]], 1), pos[4])
    m = PlyData.read(str(d / "objects_00004.ply"))
    np.testing.assert_allclose(np.stack([m["vertex"][c] for c in "xyz"], 1), posed[4].vertices, atol=1e-12)
    np.testing.assert_array_equal(np.stack(m["face"]["vertex_indices"]), posed[4].faces)
    assert json.loads((d / "episode.json").read_text())["objects"][2]["name"] == "paddle"


def test_npz_round_trip(tmp_path):
    src = write_rollout(tmp_path / "r.h5", episodes=2, frames=10, side=4)
    (out,) = export(src, "npz", tmp_path / "npz")
    z = np.load(out)  # allow_pickle stays False: no object arrays
    with TrajectoryFile(src) as tf:
        ep = tf.episode(1)
        np.testing.assert_array_equal(z["00001/positions"], ep.positions[()])
        np.testing.assert_array_equal(z["00001/predicted"], ep.predicted[()])
        np.testing.assert_array_equal(z["00001/poses"], ep.poses)
        v, f = ep.meshes["paddle"]
    assert list(z["episodes"]) == ["00000", "00001"] and list(z["00001/object_names"]) == ["floor", "box", "paddle"]
    np.testing.assert_array_equal(z["meshes/paddle/vertices"], v)
    np.testing.assert_array_equal(z["meshes/paddle/faces"], f)
    assert float(z["dt"]) == pytest.approx(DT, rel=1e-12)


LAGRANGEBENCH_KEYS = {  # what LagrangeBench's H5Dataset, case set-up and runner read, and the types
    "dim": int, "dt": float, "dx": float, "write_every": int, "bounds": list, "periodic_boundary_conditions": list,
    "default_connectivity_radius": float, "num_particles_max": int, "vel_mean": list, "vel_std": list,
    "acc_mean": list, "acc_std": list, "sequence_length_train": int, "num_trajs_train": int,
    "sequence_length": int,  # DeepMind's learning_to_simulate
}


def test_lagrangebench_layout_and_schema(source, tmp_path):
    export(source, "lagrangebench", tmp_path / "lb")
    meta = json.loads((tmp_path / "lb" / "metadata.json").read_text())
    for key, tp in LAGRANGEBENCH_KEYS.items():
        assert isinstance(meta[key], tp), key
    assert np.shape(meta["bounds"]) == (3, 2) and meta["periodic_boundary_conditions"] == [False] * 3
    pos, poses, _ = _truth(source, 1)
    with h5py.File(tmp_path / "lb" / "train.h5", "r") as f:
        keys = list(f.keys())
        assert keys == ["00000", "00001"] and f["00000/position"].shape[0] == meta["sequence_length_train"] == 12
        x, types = f["00001/position"][()], f["00001/particle_type"][()]
    n = pos.shape[1]
    np.testing.assert_array_equal(x[:, :n], pos)
    assert set(types[:n]) == {0} and {1, 2} <= set(types[n:])
    lo, hi = np.array(meta["bounds"]).T
    assert np.all(x >= lo) and np.all(x <= hi)
    assert meta["num_particles_max"] >= len(types)
    # moving-wall particles follow the paddle: frame 11 minus frame 0 is the paddle's translation
    moving = types == 2
    np.testing.assert_allclose(x[11, moving] - x[0, moving], np.broadcast_to(poses[11, 2, :3] - poses[0, 2, :3], (moving.sum(), 3)),
                               atol=1e-6)


def test_lagrangebench_statistics_are_unscaled_differences(source, tmp_path):
    export(source, "lagrangebench", tmp_path / "lb")
    meta = json.loads((tmp_path / "lb" / "metadata.json").read_text())
    with TrajectoryFile(source) as tf:
        trajs = [tf.episode(i).positions[()].astype(np.float64) for i in range(2)]
    vel = np.concatenate([np.diff(p, axis=0).reshape(-1, 3) for p in trajs])
    acc = np.concatenate([np.diff(p, n=2, axis=0).reshape(-1, 3) for p in trajs])
    # float32 positions differenced: errors ~1e-8 m against displacements ~1e-2 m per frame
    np.testing.assert_allclose(meta["vel_mean"], vel.mean(0), atol=1e-7)
    np.testing.assert_allclose(meta["vel_std"], vel.std(0), rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(meta["acc_mean"], acc.mean(0), atol=1e-7)
    np.testing.assert_allclose(meta["acc_std"], acc.std(0), rtol=1e-3, atol=1e-7)


def test_lagrangebench_second_split_keeps_training_statistics(source, tmp_path):
    export(source, "lagrangebench", tmp_path / "lb", episodes=[0])
    before = json.loads((tmp_path / "lb" / "metadata.json").read_text())
    export(source, "lagrangebench", tmp_path / "lb", episodes=[1], split="test", frames=8)
    after = json.loads((tmp_path / "lb" / "metadata.json").read_text())
    assert after["vel_std"] == before["vel_std"] and after["stats_split"] == "train"
    assert after["sequence_length_test"] == 8 and after["num_trajs_test"] == 1 and after["sequence_length_train"] == 12
    with h5py.File(tmp_path / "lb" / "test.h5", "r") as f:
        assert f["00000/position"].shape[0] == 8 and f["00000"].attrs["source_episode"] == "00001"


def test_lagrangebench_rejects_other_settings(source, tmp_path):
    export(source, "lagrangebench", tmp_path / "lb")
    with pytest.raises(FluidmanipError, match="default_connectivity_radius"):
        export(source, "lagrangebench", tmp_path / "lb", split="valid", radius=0.05)
    assert not (tmp_path / "lb" / "valid.h5").exists()


def test_boundary_samples_cover_the_surface_at_spacing():
    from exchange_fixtures import scene_meshes
    import trimesh
    from scipy.spatial import cKDTree

    from fluidmanip.interop.boundary import THIN_RADIUS

    v, f = scene_meshes()["box"]
    mesh = trimesh.Trimesh(v, f)
    pts = sample_mesh(v, f, SPACING)
    d, _ = cKDTree(pts).query(pts, k=2)
    assert d[:, 1].min() >= THIN_RADIUS * SPACING * (1 - 1e-9)
    assert 0.8 < len(pts) * SPACING**2 / mesh.area < 1.3  # about a lattice's one point per spacing^2
    probe, _ = trimesh.sample.sample_surface(mesh, 2000, seed=1)
    gap, _ = cKDTree(pts).query(probe)
    # maximal among candidates: a surface point is within the thinning radius plus a candidate hole
    assert gap.max() < SPACING


def test_per_frame_export_refuses_a_folder_with_files(source, tmp_path):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(FluidmanipError, match="not empty"):
        export(source, "vtk", out)
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def test_interrupted_export_leaves_nothing(source, tmp_path, monkeypatch):
    calls = []

    def failing(*args, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kw)

    real = meshio.write
    monkeypatch.setattr(vtk_mod.meshio, "write", failing)
    with pytest.raises(KeyboardInterrupt):
        export(source, "vtk", tmp_path / "out")
    assert list(tmp_path.iterdir()) == []


def test_predicted_needs_a_rollout(source, tmp_path):
    with pytest.raises(FluidmanipError, match="rollout file"):
        export(source, "npz", tmp_path / "x", predicted=True)


def test_exports_get_ordinary_permissions(source, tmp_path):
    import os
    import stat

    mask = os.umask(0)
    os.umask(mask)
    (out,) = export(source, "npz", tmp_path / "npz")
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~mask
    export(source, "ply", tmp_path / "ply")
    assert stat.S_IMODE((tmp_path / "ply").stat().st_mode) == 0o777 & ~mask
