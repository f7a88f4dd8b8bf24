"""Importing another solver's per-frame particle files: a small synthetic SPlisHSPlasH-style VTK
export (binary legacy VTK, big-endian, particles re-sorted every frame, y-up, millimetres) and a
PLY series, with the objects from a scene YAML."""

import numpy as np
import pytest
import trimesh
import yaml
from plyfile import PlyData, PlyElement

from fluidmanip.data.episodes import EpisodeFile, validate
from fluidmanip.errors import FluidmanipError
from fluidmanip.interop.importer import import_episodes
from fluidmanip.scenes.scene_config import initial_pose, load_scene_config
from fluidmanip.scenes.motions import make_motion

DT = 0.02


def write_splishsplash_vtk(path, points, ids, velocity):
    """Legacy VTK 4.1 as SPlisHSPlasH writes it: binary big-endian unstructured grid of vertex cells,
    ``SCALARS id unsigned_int`` and a ``FIELD`` of further attributes."""
    n = len(points)
    with open(path, "wb") as f:
        f.write(b"# vtk DataFile Version 4.1\nSPlisHSPlasH particle data\nBINARY\nDATASET UNSTRUCTURED_GRID\n")
        f.write(f"POINTS {n} float\n".encode() + points.astype(">f4").tobytes() + b"\n")
        cells = np.stack([np.ones(n), np.arange(n)], 1).astype(">u4")
        f.write(f"CELLS {n} {2 * n}\n".encode() + cells.tobytes() + b"\n")
        f.write(f"CELL_TYPES {n}\n".encode() + np.ones(n, ">i4").tobytes() + b"\n")
        f.write(f"POINT_DATA {n}\n".encode())
        f.write(b"SCALARS id unsigned_int 1\nLOOKUP_TABLE id_table\n" + ids.astype(">u4").tobytes() + b"\n")
        f.write(b"FIELD FieldData 1\n" + f"velocity 3 {n} float\n".encode() + velocity.astype(">f4").tobytes() + b"\n")


def truth(frames=9, n=60, seed=0):
    """World-frame (z-up, m) positions ``[T, N, 3]`` of a falling, spreading block."""
    rng = np.random.default_rng(seed)
    x0 = rng.uniform([-0.03, -0.03, 0.05], [0.03, 0.03, 0.09], (n, 3))
    v = rng.normal(0, 0.3, (n, 3))
    t = np.arange(frames)[:, None, None] * DT
    return (x0 + v * t + 0.5 * np.array([0, 0, -9.81]) * t**2).astype(np.float32)


def splishsplash_export(root, world, seed=1):
    """SPlisHSPlasH-like output folder ``root/vtk/ParticleData_Fluid_<frame>.vtk`` (frames from 1)."""
    rng = np.random.default_rng(seed)
    (root / "vtk").mkdir(parents=True)
    for t, x in enumerate(world):
        yup_mm = np.stack([x[:, 0], x[:, 2], -x[:, 1]], 1) * 1000.0  # inverse of (x, y, z) -> (x, -z, y)
        order = rng.permutation(len(x))  # the solver's own particle order this frame
        write_splishsplash_vtk(root / "vtk" / f"ParticleData_Fluid_{t + 1}.vtk", yup_mm[order], order,
                               np.zeros_like(yup_mm))
    return root


@pytest.fixture
def scene_yaml(tmp_path):
    trimesh.creation.box([0.04, 0.04, 0.04]).export(tmp_path / "block.stl")
    cfg = {"name": "imported_pour", "dt": DT, "objects": [
        {"name": "floor", "mesh": "floor", "plane": True},
        {"name": "block", "mesh": str(tmp_path / "block.stl"), "kinematic": True, "position": [0.1, 0, 0.02],
         "motion": {"type": "velocities", "linear": [[0, [0.2, 0, 0]]], "smoothing": 1}},
    ], "liquid": []}
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_splishsplash_vtk_import_follows_ids_units_and_axes(tmp_path, scene_yaml):
    world = truth()
    src = splishsplash_export(tmp_path / "run", world)
    import_episodes([src], scene_yaml, tmp_path / "imported.h5", scale=0.001, up="y")
    with EpisodeFile(tmp_path / "imported.h5") as ef:
        ep = ef.load(0)
        dt = ef.meta["dt"]
    # float32 millimetres scaled to metres: ~1e-8 m rounding against positions ~0.1 m
    np.testing.assert_allclose(ep.positions, world, atol=1e-6)
    assert dt == DT


def test_imported_file_validates_and_has_the_scene_motion(tmp_path, scene_yaml):
    world = truth(frames=7)
    splishsplash_export(tmp_path / "run", world)
    import_episodes([tmp_path / "run"], scene_yaml, tmp_path / "imported.h5", scale=0.001, up="y")
    summary, problems = validate(tmp_path / "imported.h5")
    assert problems == [] and summary["frames"] == [7] and summary["particles"] == [60, 60]
    cfg = load_scene_config(scene_yaml)
    block = cfg.objects[1]
    with EpisodeFile(tmp_path / "imported.h5") as ef:
        ep = ef.load(0)
    np.testing.assert_allclose(ep.poses[:, 1], make_motion(block.motion, initial_pose(block), 7, DT), atol=1e-12)
    assert [o.name for o in ep.objects] == ["floor", "block"] and ep.objects[0].plane and ep.objects[1].kinematic


def write_ply_series(folder, world, prefix="frame_"):
    folder.mkdir(parents=True)
    for t, x in enumerate(world):
        v = np.empty(len(x), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
        v["x"], v["y"], v["z"] = x.T
        PlyData([PlyElement.describe(v, "vertex")], text=True).write(str(folder / f"{prefix}{t:04d}.ply"))


def test_ply_series_of_several_episodes(tmp_path, scene_yaml):
    a, b = truth(frames=6, seed=2), truth(frames=8, seed=3)
    write_ply_series(tmp_path / "a", a)
    write_ply_series(tmp_path / "b", b)
    summary = import_episodes([tmp_path / "a", tmp_path / "b"], scene_yaml, tmp_path / "two.h5")
    assert [e["frames"] for e in summary["episodes"]] == [6, 8]
    with EpisodeFile(tmp_path / "two.h5") as ef:
        np.testing.assert_array_equal(ef.load(1).positions, b)
        assert ef.load(1).poses.shape == (8, 2, 7)


def test_spacing_is_estimated_from_a_lattice(tmp_path, scene_yaml):
    g = np.arange(6) * 0.005
    lattice = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    write_ply_series(tmp_path / "lat", np.stack([lattice, lattice + [0, 0, 0.001]]).astype(np.float32))
    summary = import_episodes([tmp_path / "lat"], scene_yaml, tmp_path / "lat.h5")
    assert summary["spacing"] == pytest.approx(0.005, rel=1e-5)


def test_changing_particle_count_is_refused_and_nothing_written(tmp_path, scene_yaml):
    world = truth(frames=4)
    write_ply_series(tmp_path / "s", world)
    x = world[2][:-1]
    v = np.empty(len(x), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    v["x"], v["y"], v["z"] = x.T
    PlyData([PlyElement.describe(v, "vertex")]).write(str(tmp_path / "s" / "frame_0002.ply"))
    with pytest.raises(FluidmanipError, match="emitted or deleted"):
        import_episodes([tmp_path / "s"], scene_yaml, tmp_path / "out.h5")
    assert not (tmp_path / "out.h5").exists() and not list(tmp_path.glob(".out.h5*"))


def test_two_series_in_one_folder_need_a_pattern(tmp_path, scene_yaml):
    world = truth(frames=3)
    write_ply_series(tmp_path / "s", world, prefix="Fluid_")
    for t, x in enumerate(world):
        v = np.empty(len(x), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
        v["x"], v["y"], v["z"] = x.T
        PlyData([PlyElement.describe(v, "vertex")]).write(str(tmp_path / "s" / f"Oil_{t}.ply"))
    with pytest.raises(FluidmanipError, match="--pattern"):
        import_episodes([tmp_path / "s"], scene_yaml, tmp_path / "out.h5")
    summary = import_episodes([tmp_path / "s"], scene_yaml, tmp_path / "out.h5", pattern="Oil_*")
    assert summary["episodes"][0]["frames"] == 3


def test_a_file_that_is_not_vtk_is_named(tmp_path, scene_yaml):
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "p_1.vtk").write_text("this is not vtk\n")
    with pytest.raises(FluidmanipError, match="p_1.vtk is not a readable VTK file"):
        import_episodes([tmp_path / "s"], scene_yaml, tmp_path / "out.h5")
