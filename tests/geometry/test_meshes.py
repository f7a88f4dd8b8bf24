"""Catalog meshes: valid solids with real walls, the stated sizes and cavities, an open teapot spout."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from fluidmanip.errors import MeshError
from fluidmanip.geometry import meshes
from fluidmanip.geometry.mesh_catalog import CATALOG, MeshEntry, MeshRole, get_mesh, list_meshes
from fluidmanip.geometry.loading import grid_points, ray_distance, signed_distance

NAMES = ["vase", "beaker", "wine_bottle", "martini", "wine", "floor", "pot", "stick", "ladle", "drum", "teapot"]

# stated extents (x, y, z) in metres; checked to +-10 %
EXTENTS = {
    "vase": (0.09, 0.09, 0.12),
    "beaker": (0.10, 0.09, 0.12),  # lip 1 cm beyond the 4.5 cm radius on +x
    "wine_bottle": (0.10, 0.10, 0.20),
    "martini": (0.14, 0.14, 0.125),  # foot 5 mm + stem 5 cm + bowl 7 cm
    "wine": (0.11, 0.11, 0.135),  # foot 5 mm + stem 5 cm + bowl 8 cm
    "floor": (1.5, 1.5, 0.02),
    "pot": (0.13, 0.13, 0.09),
    "stick": (0.012, 0.012, 0.20),
    # bowl r 3.2 cm; handle from the rim, 18 cm at 60 deg, r 5 mm
    "ladle": (0.032 + 0.03 + 0.18 * 0.5 + 0.005, 0.064, 0.032 + 0.18 * np.sin(np.radians(60)) + 0.005),
    "drum": (0.15, 0.15, 0.13),
    # Newell's data spans x in [-3.0, 3.3], z in [0, 3.15] units of 2.5 cm, plus the wall
    "teapot": (6.3 * 0.025 + 0.0045, 0.1045, 3.15 * 0.025 + 0.0045),
}

MIN_WALL = {"pot": 0.0048, "drum": 0.0048, "stick": 0.0115, "floor": 0.019}
DEFAULT_MIN_WALL = 0.0038

# containers: (fill height z in the body frame or None for the rim/top, expected cavity volume in mL, tolerance)
CAVITIES = {
    "vase": (0.06, 262.0, 0.1),  # the training fill (~240 mL) sits below half its height
    "beaker": (None, 607.0, 0.1),  # pi 4.1^2 11.5
    "wine_bottle": (0.08, 490.0, 0.1),  # the body below the shoulder
    "martini": (None, 331.0, 0.1),  # cone, inner rim r 6.72 cm, depth 7 cm
    "wine": (None, 480.0, 0.1),
    "pot": (0.045, 452.0, 0.1),  # 4 cm of liquid above the 5 mm bottom: pi 6^2 4
    "drum": (None, 1847.0, 0.05),  # pi 7^2 12
    "ladle": (0.0, 46.0, 0.1),  # the hemisphere: 2/3 pi 2.8^3
    "teapot": (0.0622, 335.0, 0.12),  # body below its rim
}


@pytest.fixture(scope="module")
def catalog_meshes():
    return {n: get_mesh(n) for n in NAMES}


def smooth_normals(mesh, points, faces):
    """Vertex normals interpolated at surface points (robust to sliver facets)."""
    bary = trimesh.triangles.points_to_barycentric(mesh.triangles[faces], points)
    n = np.einsum("ij,ijk->ik", bary, mesh.vertex_normals[mesh.faces[faces]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def wall_thickness(mesh, n=4000, seed=0):
    """Distance from sampled surface points to where a ray cast inward (along minus the normal) exits.

    Each point uses the longer of two inward directions: the facet normal and the interpolated
    vertex normal (a thin wall is thin along both; a single sliver facet's normal can be off).
    """
    pts, fi = trimesh.sample.sample_surface(mesh, n, seed=seed)
    nf = mesh.face_normals[fi]
    start = pts - 1e-6 * nf
    tf = ray_distance(mesh, start, -nf)
    ts = ray_distance(mesh, start, -smooth_normals(mesh, pts, fi))
    return np.maximum(tf, ts), pts


def inside_container(mesh, pts):
    """Points where rays along +-x, +-y and -z all hit the mesh (i.e. inside the vessel's hull)."""
    ok = np.ones(len(pts), dtype=bool)
    for d in ([1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, -1]):
        ok &= np.isfinite(ray_distance(mesh, pts, np.array(d, dtype=float)))
    return ok


def cavity_points(mesh, spacing, z_max=None, clearance=0.0):
    """Lattice points (``spacing`` m) outside the solid by ``clearance``, inside the container, below ``z_max``."""
    lo, hi = mesh.bounds
    axes = [np.arange(lo[i] + spacing / 2, hi[i], spacing) for i in range(3)]
    p = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    if z_max is not None:
        p = p[p[:, 2] < z_max]
    p = p[signed_distance(mesh, p, 0.05) > clearance]
    return p[inside_container(mesh, p)]


# ---------------------------------------------------------------------------------------------


def test_catalog_entries():
    assert list_meshes() == list(CATALOG) and sorted(NAMES) == sorted(CATALOG)
    roles = {n: CATALOG[n].role for n in NAMES}
    assert roles["vase"] is MeshRole.JUG and roles["martini"] is MeshRole.CUP
    assert roles["floor"] is MeshRole.FLOOR and roles["ladle"] is MeshRole.TOOL and roles["drum"] is MeshRole.CONTAINER
    assert list_meshes(MeshRole.CUP) == ["martini", "wine"]
    entry = CATALOG["vase"]
    assert isinstance(entry, MeshEntry) and entry.description
    with pytest.raises(dataclasses.FrozenInstanceError):
        entry.name = "x"  # type: ignore[misc]


def test_get_mesh_returns_copies():
    a = get_mesh("vase")
    a.apply_translation([1.0, 0.0, 0.0])
    b = get_mesh("vase")
    assert b.bounds[0, 2] == pytest.approx(0.0) and abs(b.centroid[0]) < 1e-3


def test_unknown_name():
    with pytest.raises(MeshError) as e:
        get_mesh("kettle")
    msg = str(e.value)
    assert "kettle" in msg and "vase" in msg and "teapot" in msg and "\n" not in msg


@pytest.mark.parametrize("name", NAMES)
def test_valid_solid(catalog_meshes, name):
    m = catalog_meshes[name]
    assert m.is_watertight and m.is_winding_consistent and m.is_volume
    assert m.volume > 0
    assert m.area_faces.min() > 1e-12
    lo, hi = (400, 3000) if name == "teapot" else (400, 1500)
    assert lo <= len(m.vertices) <= hi


@pytest.mark.parametrize("name", NAMES)
def test_extents(catalog_meshes, name):
    m = catalog_meshes[name]
    ext = m.bounds[1] - m.bounds[0]
    np.testing.assert_allclose(ext, EXTENTS[name], rtol=0.1)
    if name == "floor":
        assert m.bounds[1, 2] == pytest.approx(0.0, abs=1e-9)
        np.testing.assert_allclose(m.bounds[:, :2], [[-0.75, -0.75], [0.75, 0.75]], atol=1e-9)
        assert (np.abs(m.vertices[:, 2]) < 1e-9).sum() >= 16 * 16
    elif name == "ladle":
        assert np.linalg.norm(m.vertices[m.vertices[:, 2] < -0.03][:, :2], axis=1).max() < 0.01  # bowl centred
    else:
        assert m.bounds[0, 2] == pytest.approx(0.0, abs=1e-6)  # stands on z = 0
        low = m.triangles_center[:, 2] < 1e-3  # the bottom's faces: their area centre is the origin
        c = (m.triangles_center[low] * m.area_faces[low, None]).sum(axis=0) / m.area_faces[low].sum()
        assert np.abs(c[:2]).max() < 0.003


@pytest.mark.parametrize("name", NAMES)
def test_wall_thickness(catalog_meshes, name):
    t, pts = wall_thickness(catalog_meshes[name])
    need = MIN_WALL.get(name, DEFAULT_MIN_WALL)
    i = int(np.argmin(t))
    assert t[i] >= need, f"{name}: wall {t[i] * 1000:.2f} mm at {pts[i]}"


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CAVITIES))
def test_cavity_volume(catalog_meshes, name):
    m = catalog_meshes[name]
    z_max, ml, tol = CAVITIES[name]
    vol = len(cavity_points(m, 0.003, z_max)) * 0.003**3 * 1e6
    assert vol == pytest.approx(ml, rel=tol)


def test_training_jug_fill():
    # the training fill (~1.1K particles at 6 mm spacing) fits below half the vase's height
    n = len(cavity_points(get_mesh("vase"), 0.006, 0.06))
    assert n >= 1100


@pytest.mark.parametrize("name", ["beaker", "teapot"])
def test_not_rotationally_symmetric(catalog_meshes, name):
    m = catalog_meshes[name]
    assert m.bounds[1, 0] > -m.bounds[0, 0] + 0.005  # the spout reaches further on +x
    pts = trimesh.sample.sample_surface(m, 800, seed=1)[0]
    rot = trimesh.transformations.rotation_matrix(np.pi / 2, [0, 0, 1])
    moved = trimesh.transform_points(pts, rot)
    assert np.abs(signed_distance(m, moved, 0.1)).max() > 0.005


def test_vase_is_rotationally_symmetric(catalog_meshes):
    m = catalog_meshes["vase"]
    pts = trimesh.sample.sample_surface(m, 800, seed=1)[0]
    moved = trimesh.transform_points(pts, trimesh.transformations.rotation_matrix(np.pi / 2, [0, 0, 1]))
    assert np.abs(signed_distance(m, moved, 0.1)).max() < 0.001


def test_beaker_spout_points_to_plus_x(catalog_meshes):
    m = catalog_meshes["beaker"]
    top = m.vertices[m.vertices[:, 2] > 0.11]
    r = np.hypot(top[:, 0], top[:, 1])
    far = top[r > 0.047]
    assert len(far) and np.all(far[:, 0] > 0) and np.abs(np.arctan2(far[:, 1], far[:, 0])).max() < np.radians(40)


def _cavity_grid(mesh, pitch, clearance):
    lo, hi = mesh.bounds[0] - pitch, mesh.bounds[1] + pitch
    origin, pts, shape = grid_points(lo, hi, pitch)
    sd = signed_distance(mesh, pts, 0.05)
    return origin, pts, shape, sd > clearance


@pytest.mark.slow
def test_teapot_spout_open_and_body_closed(catalog_meshes):
    m = catalog_meshes["teapot"]
    pitch, clearance = 0.003, 0.003  # particle-sized: 3 mm from every surface
    origin, pts, shape, free = _cavity_grid(m, pitch, clearance)
    body = tuple(np.round((np.array([0.0, 0.0, 0.03]) - origin) / pitch).astype(int))
    assert free.reshape(shape)[body]
    struct = np.ones((3, 3, 3), dtype=bool)
    # 1) through the inside of the vessel (rays +-x, +-y, -z hit) the body reaches the spout tip
    inside = (free & inside_container(m, pts)).reshape(shape)
    lab, _ = ndimage.label(inside, structure=struct)
    reach = origin + pitch * np.argwhere(lab == lab[body])
    tip = reach[(reach[:, 0] > 0.07) & (reach[:, 2] > 0.05)]
    assert len(tip) > 0, "no particle-sized path from the body into the spout tip"
    # 2) with the spout region blocked, the body cavity is sealed from the outside
    sealed = free.reshape(shape).copy()
    x = origin[0] + pitch * np.arange(shape[0])
    sealed[x > 0.045] = False
    lab, _ = ndimage.label(sealed, structure=struct)
    edge = np.concatenate([lab[[0, -1]].ravel(), lab[:, [0, -1]].ravel(), lab[:, :, [0, -1]].ravel()])
    assert lab[body] not in set(edge.tolist())
    # 3) and without blocking it, liquid can leave: the body connects to the outside via the spout
    lab, _ = ndimage.label(free.reshape(shape), structure=struct)
    assert lab[body] == lab[0, 0, 0]


def test_drum_is_closed_and_fins():
    m = get_mesh("drum")
    # the cavity is sealed: its centre is outside the solid but enclosed
    c = np.array([[0.0, 0.0, 0.065]])
    assert signed_distance(m, c)[0] > 0.05
    assert len(m.split(only_watertight=False)) == 2  # outer shell + inner cavity shell
    finned = meshes.drum(fins=4)
    assert finned.is_volume and finned.volume > m.volume
    plate = 4 * 0.015 * 0.005 * 0.12
    assert finned.volume - m.volume == pytest.approx(plate, rel=0.05)


def test_builder_variants():
    small = meshes.vase(height=0.08, radius=0.03)
    assert small.is_volume and (small.bounds[1] - small.bounds[0])[2] == pytest.approx(0.08, rel=0.02)
    wide = meshes.beaker(spout_length=0.015)
    assert wide.is_volume and wide.bounds[1, 0] == pytest.approx(0.06, abs=0.002)
    cup = meshes.martini(rim_radius=0.05, depth=0.05)
    assert cup.is_volume and cup.bounds[1, 0] == pytest.approx(0.05, abs=1e-3)
    s = meshes.stick(radius=0.004, length=0.1)
    assert s.is_volume and s.bounds[1, 2] == pytest.approx(0.1)
