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


def _block_on_edge(rays: int):
    """A 5 x 5 x 5 lattice of liquid sitting across the top edge of a 10 cm block, one frame later: the solver's
    densities of the start, the start and the end positions."""
    from fluidmanip.scenes.seeding import lattice

    block = trimesh.creation.box([0.1, 0.1, 0.1])
    pts = lattice([-2 * S, 0.05 - 2.5 * S, 0.05 + 0.5 * S], [3 * S, 0.05 + 2.5 * S, 0.05 + 5.5 * S], S)
    obj = SceneObject("block", "block", np.asarray(block.vertices, np.float32), np.asarray(block.faces, np.int32),
                      ObjectType.STATIONARY)
    p0 = pose.make_pose([0.0, 0.0, 0.0])
    scene = Scene("edge", (obj,), p0[None, None].repeat(2, 0), pts.astype(np.float32), settle_frames=0)
    solver = PBFSolver(replace(PBFParams(), edge_rays=rays))
    state = solver.init(scene)
    dens = solver.densities()
    end = solver.step(state, scene.poses[1])
    return dens, pts, end.positions


def test_the_solver_uses_the_coverage_in_density_and_push():
    """Liquid over a convex edge: its particles beside the edge (closest point on the edge) read less wall density
    with edge rays; over the face they read the same; and the weaker push leaves them lower a frame later."""
    d0, pts, x0 = _block_on_edge(0)
    d1, _, x1 = _block_on_edge(64)
    beside = pts[:, 1] > 0.05 + 0.2 * S  # past the edge: the block's corner is their nearest solid
    over = pts[:, 1] < 0.05 - 2.5 * S + 1.5 * S  # the first rows over the face, a kernel radius from the edge
    low = pts[:, 2] < 0.05 + 1.6 * S  # the layers the wall reaches
    assert (beside & low).sum() >= 5 and (over & low).sum() >= 5
    assert np.all(d1[beside & low] <= d0[beside & low] + 1e-6)
    assert (d1[beside & low] < d0[beside & low] - 0.02).sum() >= 4  # those within the corner's reach
    np.testing.assert_allclose(d1[over & low], d0[over & low], atol=2e-3)
    assert x1[beside & low, 2].mean() < x0[beside & low, 2].mean() - 1e-6  # about 3 um in this one frame


@pytest.mark.parametrize("scale", [0.0, 0.4, 1.7])
def test_the_density_kernels_scale_the_wall_terms(scale):
    """``compute_lambda`` and ``apply_delta`` on one particle without neighbours over one wall plane: the wall's
    density and its push both carry the coverage factor."""
    import warp as wp

    from fluidmanip.groundtruth import kernels

    solver = PBFSolver(PBFParams())
    k, table = solver.kernel, solver.wall_table
    one = lambda v, dt=float: wp.array(v, dtype=dt, device="cpu")  # noqa: E731
    x = one([[0.0, 0.0, 0.4 * S]], wp.vec3)
    nbrs, counts = one(np.zeros(4, np.int32), wp.int32), one(np.zeros(1, np.int32), wp.int32)
    wall_n, wall_off = one([[0.0, 0.0, 1.0]], wp.vec3), one([0.0])

    def run(sc: float):
        cover = one([sc])
        lam, dens, out = one([0.0]), one([0.0]), one([[0.0, 0.0, 0.0]], wp.vec3)
        wp.launch(kernels.compute_lambda, 1, inputs=[x, nbrs, counts, 4, k, 1, 1, wall_n, wall_off, table, cover],
                  outputs=[lam, dens], device="cpu")
        fixed = one([-1.0e-6])  # the same lambda for both, so the push compares the wall terms alone
        wp.launch(kernels.apply_delta, 1, inputs=[x, nbrs, counts, 4, k, fixed, 1, 1, wall_n, wall_off, table, cover],
                  outputs=[out], device="cpu")
        return float(dens.numpy()[0]) * solver.rho0, out.numpy()[0] - x.numpy()[0]

    self_rho, no_push = run(0.0)  # the particle's own kernel alone
    np.testing.assert_array_equal(no_push, 0.0)
    rho1, push1 = run(1.0)
    rho, push = run(scale)
    assert rho1 - self_rho > 0.1 * self_rho  # the wall does add density at this distance
    assert rho - self_rho == pytest.approx(scale * (rho1 - self_rho), rel=1e-4, abs=1e-3)
    assert abs(push1[2]) > 0
    np.testing.assert_allclose(push, scale * push1, rtol=1e-3, atol=1e-9)
