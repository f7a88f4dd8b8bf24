"""Edge-aware wall density (``edge_rays``): the tangent half-space's wall density scaled by the share of it that lies
behind the body's surface, seen along rays from the particle."""

from dataclasses import replace

import numpy as np
import pytest
import trimesh

from fluidmanip.geometry import pose
from fluidmanip.groundtruth.params import PBFParams
from fluidmanip.groundtruth.solver import PBFSolver, sphere_directions
from fluidmanip.scenes.scene import ObjectType, Scene, SceneObject

S = 0.006


def _coverage(mesh: trimesh.Trimesh, points, rays: int = 64, turn=None) -> np.ndarray:
    """``[N]`` the wall coverage of ``mesh`` (posed by ``turn``, a 4 x 4 transform, or at the origin) at ``points``."""
    pts = np.asarray(points, dtype=np.float64)
    p0 = pose.make_pose([0.0, 0.0, 0.0])
    if turn is not None:
        p0 = pose.make_pose(turn[:3, 3], pose.quat_from_matrix(turn[:3, :3]))
        pts = pts @ turn[:3, :3].T + turn[:3, 3]
    obj = SceneObject("wall", "wall", np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.int32),
                      ObjectType.STATIONARY)
    scene = Scene("probe", (obj,), p0[None, None].repeat(2, 0), pts.astype(np.float32), settle_frames=0)
    solver = PBFSolver(replace(PBFParams(), edge_rays=rays))
    solver.init(scene)
    return solver.wall_coverage()[0]


def test_sphere_directions_are_unit_and_balanced():
    d = sphere_directions(64)
    assert d.shape == (64, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-6)
    assert np.abs(d.mean(0)).max() < 0.02


@pytest.mark.parametrize("thickness", [0.004, 0.03])
def test_a_flat_wall_keeps_the_half_space_whatever_its_thickness(thickness):
    """Above the middle of a slab (4 mm: thinner than the kernel; 30 mm: thicker), every ray towards it meets the
    face where the tangent plane's does: coverage 1, so a flat wall's density is unchanged."""
    slab = trimesh.creation.box([0.2, 0.2, thickness])
    top = thickness / 2
    pts = [[0.01, -0.02, top + d * S] for d in (0.3, 0.5, 1.0, 1.4)]
    np.testing.assert_allclose(_coverage(slab, pts), 1.0, atol=2e-4)


def test_coverage_turns_with_the_body():
    slab = trimesh.creation.box([0.2, 0.2, 0.004])
    turn = trimesh.transformations.rotation_matrix(0.7, [1.0, 0.3, 0.0])
    turn[:3, 3] = [0.05, -0.02, 0.3]
    pts = [[0.0, 0.0, 0.002 + 0.5 * S], [0.1 - 0.5 * S, 0.0, 0.002 + 0.5 * S]]  # over the face; past the edge
    plain, turned = _coverage(slab, pts), _coverage(slab, pts, turn=turn)
    np.testing.assert_allclose(turned, plain, atol=0.02)
    assert plain[0] == pytest.approx(1.0, abs=2e-4)


def test_a_convex_edge_counts_less_and_a_concave_corner_more():
    """Beside the edge of a block (closest point on the edge), the solid fills part of the tangent half-space only;
    in the corner of an open box the floor and the side both lie behind the surface."""
    block = trimesh.creation.box([0.1, 0.1, 0.1])  # faces at +-0.05
    diag = 0.05 + 0.7 * S / np.sqrt(2.0)
    over_edge = _coverage(block, [[0.0, diag, diag], [0.0, 0.05 - 3 * S, 0.05 + 0.5 * S]])
    # diagonal to a right-angled edge: the kernel's weight in the quarter-space over that in the tangent half-space,
    # by Monte Carlo over the kernel ball
    rng = np.random.default_rng(0)
    h = PBFParams().h
    off = rng.uniform(-h, h, (400_000, 3))
    w = np.clip(h * h - (off**2).sum(1), 0.0, None) ** 3
    q = off + [0.0, diag, diag]
    n = np.array([0.0, 1.0, 1.0]) / np.sqrt(2.0)
    half = (q - [0.0, 0.05, 0.05]) @ n < 0.0
    wedge = (q[:, 1] < 0.05) & (q[:, 2] < 0.05)
    assert over_edge[0] == pytest.approx(w[wedge].sum() / w[half].sum(), abs=0.03)
    assert over_edge[0] < 0.4
    assert over_edge[1] == pytest.approx(1.0, abs=2e-4)  # over the face, a kernel radius from the edge
    walls = [trimesh.creation.box([0.1, 0.1, 0.01]), trimesh.creation.box([0.01, 0.1, 0.1])]
    walls[1].apply_translation([0.045, 0.0, 0.045])  # a side wall standing on the floor slab's edge
    corner = trimesh.boolean.union(walls, engine="manifold") if hasattr(trimesh.boolean, "union") else None
    if corner is None or not corner.is_watertight:
        pytest.skip("no boolean engine for the corner solid")
    inside = _coverage(corner, [[0.04 - 0.5 * S, 0.0, 0.005 + 0.5 * S], [-0.02, 0.0, 0.005 + 0.5 * S]])
    assert inside[0] > 1.15  # both walls behind it
    assert inside[1] == pytest.approx(1.0, abs=2e-4)  # the floor alone


def test_without_edge_rays_every_coverage_is_one():
    block = trimesh.creation.box([0.1, 0.1, 0.1])
    diag = 0.05 + 0.7 * S / np.sqrt(2.0)
    np.testing.assert_array_equal(_coverage(block, [[0.0, diag, diag]], rays=0), 1.0)
