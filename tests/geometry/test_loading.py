"""User mesh loading and validation: file round trips, clear errors, thin-shell thickening."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from fluidmanip.errors import MeshError
from fluidmanip.geometry.mesh_catalog import get_mesh
from fluidmanip.geometry.loading import load_mesh, ray_distance, signed_distance, thicken, validate_solid


def one_line(e: pytest.ExceptionInfo) -> str:
    msg = str(e.value)
    assert msg and "\n" not in msg
    return msg


def open_tube(radius=0.03, height=0.06, sections=48) -> trimesh.Trimesh:
    """A cylinder's side surface only: open at both ends, zero thickness."""
    c = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    side = np.abs(c.face_normals[:, 2]) < 0.5
    return trimesh.Trimesh(c.vertices, c.faces[side], process=True)


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply"])
def test_round_trip(tmp_path, suffix):
    ref = get_mesh("martini")
    path = tmp_path / f"cup{suffix}"
    ref.export(path)
    m = load_mesh(path)
    assert m.is_volume and m.is_watertight
    assert len(m.vertices) == len(ref.vertices) and len(m.faces) == len(ref.faces)
    assert m.volume == pytest.approx(ref.volume, rel=1e-5)
    np.testing.assert_allclose(m.bounds, ref.bounds, atol=1e-6)


def test_scale(tmp_path):
    ref = get_mesh("vase")
    mm = ref.copy()
    mm.apply_scale(1000.0)  # a file in millimetres
    path = tmp_path / "vase_mm.stl"
    mm.export(path)
    m = load_mesh(path, scale=0.001)
    assert m.volume == pytest.approx(ref.volume, rel=1e-5)
    with pytest.raises(MeshError):
        load_mesh(path, scale=-1.0)


def test_missing_file(tmp_path):
    with pytest.raises(MeshError) as e:
        load_mesh(tmp_path / "nope.obj")
    assert "not found" in one_line(e)


def test_empty_and_unreadable_files(tmp_path):
    empty = tmp_path / "empty.stl"
    empty.write_bytes(b"")
    with pytest.raises(MeshError) as e:
        load_mesh(empty)
    assert "empty" in one_line(e)
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"this is not a mesh\x00\x01\x02")
    with pytest.raises(MeshError):
        load_mesh(junk)
    text = tmp_path / "text.obj"
    text.write_text("hello world\n")
    with pytest.raises(MeshError):
        load_mesh(text)


def test_unsupported_format(tmp_path):
    p = tmp_path / "model.fbx"
    p.write_text("x")
    with pytest.raises(MeshError) as e:
        load_mesh(p)
    assert "OBJ" in one_line(e)


def test_not_watertight_needs_thin_shell_option(tmp_path):
    path = tmp_path / "tube.stl"
    open_tube().export(path)
    with pytest.raises(MeshError) as e:
        load_mesh(path)
    msg = one_line(e)
    assert "watertight" in msg and "thin_shell_thickness" in msg


def test_thin_shell_becomes_solid(tmp_path):
    path = tmp_path / "tube.obj"
    open_tube().export(path)
    t = 0.004
    m = load_mesh(path, thin_shell_thickness=t)
    assert m.is_watertight and m.is_volume
    slab = 2 * np.pi * 0.03 * 0.06 * t  # side area x thickness (+ rounded rims)
    assert slab < m.volume < 1.15 * slab
    # a real slab: inward rays cross about one thickness
    pts, fi = trimesh.sample.sample_surface(m, 2000, seed=0)
    n = m.face_normals[fi]
    d = ray_distance(m, pts - 1e-6 * n, -n)
    side = np.abs(pts[:, 2]) < 0.02
    assert np.median(d[side]) == pytest.approx(t, rel=0.05) and d[side].min() > 0.9 * t
    # the hole through the tube stays open
    assert signed_distance(m, np.array([[0.0, 0.0, 0.0]]))[0] > 0.02
    assert len(m.vertices) <= 3500


def test_thicken_direct():
    disk = trimesh.creation.annulus(r_min=0.0, r_max=0.05, height=0.0001, sections=32)
    top = trimesh.Trimesh(disk.vertices, disk.faces[disk.face_normals[:, 2] > 0.5], process=True)
    plate = thicken(top, 0.005)
    assert plate.is_volume
    assert plate.volume == pytest.approx(np.pi * 0.05**2 * 0.005, rel=0.1)
    with pytest.raises(MeshError):
        thicken(top, 0.0)


def test_degenerate_mesh(tmp_path):
    # all faces have collinear vertices: zero area
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], dtype=float) * 0.01
    f = np.array([[0, 1, 2], [1, 2, 3], [0, 2, 3], [0, 1, 3]])
    flat = trimesh.Trimesh(v, f, process=False)
    path = tmp_path / "flat.ply"
    flat.export(path)
    with pytest.raises(MeshError) as e:
        load_mesh(path)
    assert "degenerate" in one_line(e)
    with pytest.raises(MeshError):
        validate_solid(flat, "flat")


def test_degenerate_faces_removed():
    box = trimesh.creation.box([0.1, 0.1, 0.1])
    faces = np.concatenate([box.faces, [[0, 0, 1], [2, 2, 2]]])  # faces with a repeated vertex
    m = validate_solid(trimesh.Trimesh(box.vertices, faces, process=False), "box")
    assert m.is_volume and len(m.faces) == 12 and m.area_faces.min() > 0


def test_sliver_face_in_closed_mesh_is_collapsed():
    box = trimesh.creation.box([0.1, 0.1, 0.1])
    f = box.faces
    # split one face (a, b, c) at the midpoint m of its edge a-b and close the seam with the
    # zero-area face (b, a, m): still watertight, but one face has no area
    a, b, c = f[0]
    v = np.concatenate([box.vertices, [0.5 * (box.vertices[a] + box.vertices[b])]])
    mid = len(v) - 1
    faces = np.concatenate([f[1:], [[a, mid, c], [mid, b, c], [b, a, mid]]])
    bad = trimesh.Trimesh(v, faces, process=False)
    assert bad.is_watertight and bad.area_faces.min() == 0.0
    m = validate_solid(bad, "box")
    assert m.is_volume and m.area_faces.min() > 0 and m.volume == pytest.approx(0.001)


def test_inverted_mesh_is_flipped(tmp_path):
    box = trimesh.creation.box([0.1, 0.2, 0.3])
    inv = trimesh.Trimesh(box.vertices, box.faces[:, ::-1], process=False)
    assert inv.volume < 0
    path = tmp_path / "inv.obj"
    inv.export(path)
    m = load_mesh(path)
    assert m.is_volume and m.volume == pytest.approx(0.006)


def test_inconsistent_winding_is_fixed():
    box = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    faces = box.faces.copy()
    faces[::3] = faces[::3, ::-1]
    bad = trimesh.Trimesh(box.vertices, faces, process=False)
    assert not bad.is_winding_consistent
    m = validate_solid(bad, "ball")
    assert m.is_volume and m.volume == pytest.approx(box.volume)


def test_validate_empty():
    with pytest.raises(MeshError) as e:
        validate_solid(trimesh.Trimesh(), "nothing")
    assert "empty" in one_line(e)
