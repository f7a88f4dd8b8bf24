"""Physics invariants of the PBF ground truth."""

from dataclasses import replace

import numpy as np
import pytest
import trimesh

from fluidmanip.geometry import pose
from fluidmanip.geometry.query import BodyMesh, closest_points
from fluidmanip.groundtruth.params import PBFParams
from fluidmanip.groundtruth.solver import PBFSolver, lattice_constants, simulate
from fluidmanip.scenes.seeding import classify_points, lattice, seed_liquid
from fluidmanip.scenes.motions import integrate_velocities
from fluidmanip.scenes.scene import ObjectType, Scene, SceneObject


def obj(name, mesh, kinematic=False, plane=False):
    return SceneObject(name, name, np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.int32),
                       ObjectType.KINEMATIC if kinematic else ObjectType.STATIONARY, plane)


def still(frames, q=1):
    poses = np.zeros((frames, q, 7))
    poses[..., 6] = 1.0
    return poses


def test_lattice_block_has_zero_density_error():
    params = PBFParams()
    rho0, d0 = lattice_constants(params)
    s = params.spacing
    pts = lattice([0, 0, 0], [10 * s, 10 * s, 10 * s], s)
    scene = Scene("block", (), np.zeros((2, 0, 7)), pts.astype(np.float32), settle_frames=0)
    solver = PBFSolver(replace(params, boundary_density=False))
    # One step from rest: interior particles of the exact lattice sit at the rest density.
    solver.step(solver.init(scene), np.zeros((0, 7)))
    interior = np.all((pts > 3 * s - 1e-9) & (pts < 7 * s + 1e-9), axis=1)
    np.testing.assert_allclose(solver.densities()[interior], 1.0, atol=2e-3)
    assert d0 > 0 and rho0 > 0


def test_free_fall_matches_gravity():
    params = PBFParams()
    s = params.spacing
    pts = lattice([0, 0, 1.0], [5 * s, 5 * s, 1.0 + 5 * s], s).astype(np.float32)
    frames = 20  # 1/3 s: g t stays below the 4 m/s speed clamp
    scene = Scene("fall", (), np.zeros((frames, 0, 7)), pts, settle_frames=0)
    traj = simulate(scene, params)
    t = np.arange(frames) / 60.0
    # Semi-implicit Euler with substeps h: z(t) = z0 - g h^2 k (k + 1) / 2 after k substeps.
    k = np.arange(frames) * params.substeps
    h = 1.0 / 60.0 / params.substeps
    expected = pts[:, 2].mean() - 9.81 * h * h * k * (k + 1) / 2
    np.testing.assert_allclose(traj[:, :, 2].mean(1), expected, atol=5e-5)
    assert abs(expected[-1] - (pts[:, 2].mean() - 0.5 * 9.81 * t[-1] ** 2)) < 0.01
    np.testing.assert_allclose(traj[:, :, :2].mean(1), np.broadcast_to(pts[:, :2].mean(0), (frames, 2)), atol=1e-5)


def box_pool(box_container, particles: int, frames: int, settle: int) -> tuple[Scene, BodyMesh]:
    """The open box at rest holding ``particles`` seeded from its bottom."""
    params = PBFParams()
    body = BodyMesh.from_trimesh(box_container)
    poses = still(frames)
    pts = seed_liquid([body], poses[0], 0, particles, params.spacing, params.rest_separation)
    return Scene("pool", (obj("box", box_container),), poses, pts, settle_frames=settle), body


@pytest.fixture(scope="module")
def settled_box(box_container):
    scene, body = box_pool(box_container, 1200, 2, 150)
    solver = PBFSolver(PBFParams())
    return solver, solver.init(scene), body


@pytest.mark.slow
def test_rest_state_keeps_density_and_does_not_drift(settled_box):
    solver, state, body = settled_box
    start = state.positions.copy()
    speeds = []
    for _ in range(60):
        state = solver.step(state, state.poses)
        speeds.append(np.linalg.norm(state.velocities, axis=1).mean())
    dens = solver.densities()
    interior = solver.counts.numpy() >= 28
    assert interior.sum() > 200
    # Measured on the returned positions (after the collisions), where the last substep's gravity
    # step is only partly undone: 1.3 % above rest at 4 x 4.
    assert abs(dens[interior].mean() - 1.0) <= 0.02
    assert np.percentile(np.abs(dens[interior] - 1.0), 95) <= 0.04
    assert np.linalg.norm(state.positions.mean(0) - start.mean(0)) < 5e-4  # centroid drift below 0.5 mm
    assert np.mean(speeds) < 0.01  # mean speed below 1 cm/s
    res = closest_points(body, state.poses[0], state.positions)
    assert (res.signed_distance > 0).all()


@pytest.mark.slow
def test_shaken_closed_box_loses_nothing(closed_box):
    """A closed box spun and shaken hard: every particle stays in the cavity; no NaN; count kept."""
    params = PBFParams()
    body = BodyMesh.from_trimesh(closed_box)
    frames = 150
    t = np.arange(frames) / 60.0
    v = np.stack([0.8 * np.cos(9 * t), 0.6 * np.sin(7 * t), 0.5 * np.cos(11 * t)], -1)
    w = np.stack([6 * np.sin(5 * t), 4 * np.cos(3 * t), 8 * np.ones_like(t)], -1)
    poses = integrate_velocities(pose.make_pose([0, 0, 0.2]), v, w, 1 / 60.0)[:, None]
    pts = seed_liquid([body], poses[0], 0, 800, params.spacing, params.rest_separation)
    scene = Scene("shake", (obj("box", closed_box, kinematic=True),), poses, pts, settle_frames=10)
    traj = simulate(scene, params)
    assert traj.shape == (frames, 800, 3) and np.isfinite(traj).all()
    for f in range(0, frames, 5):
        clear, enclosed = classify_points(body, poses[f, 0], traj[f], 0.0)
        assert clear.all() and enclosed.all(), f"frame {f}: {np.sum(~(clear & enclosed))} particles left the cavity"


def _wall_sweep(ccd: bool, substeps: int):
    """A 4 mm wall sweeps at 2 m/s through a block resting on a floor; returns particles that crossed it."""
    params = replace(PBFParams(), ccd=ccd, substeps=substeps)
    wall = trimesh.creation.box([0.004, 0.2, 0.1])
    floor = trimesh.creation.box([1.0, 1.0, 0.02])
    floor.apply_translation([0, 0, -0.01])
    frames = 20
    poses = still(frames, 2)
    x = -0.06 + 2.0 * np.arange(frames) / 60.0
    poses[:, 0, 0] = x
    poses[:, 0, 2] = 0.05
    s = params.spacing
    pts = lattice([-0.03, -0.03, 0.003], [0.03, 0.03, 0.04], s).astype(np.float32)
    pts = pts[(pts[:, 2] >= 0.0029)]
    scene = Scene("sweep", (obj("wall", wall, kinematic=True), obj("floor", floor, plane=True)), poses, pts, settle_frames=0)
    traj = simulate(scene, params)
    # Without crossing, no particle can get behind the advancing wall (200 mm wide, 100 mm tall) in 1/3 s,
    # except around its ends; count those behind it with |y| < 80 mm.
    behind = (traj[-1, :, 0] < x[-1] - 0.002) & (np.abs(traj[-1, :, 1]) < 0.08)
    return int(behind.sum())


def test_continuous_collision_stops_tunnelling():
    assert _wall_sweep(ccd=True, substeps=1) == 0
    assert _wall_sweep(ccd=False, substeps=1) > 0


@pytest.mark.slow
def test_deterministic_on_cpu(box_container):
    params = PBFParams()
    body = BodyMesh.from_trimesh(box_container)
    poses = still(30)
    poses[:, 0, 0] = np.linspace(0, 0.05, 30)
    pts = seed_liquid([body], poses[0], 0, 300, params.spacing, params.rest_separation)
    scene = Scene("det", (obj("box", box_container, kinematic=True),), poses, pts, settle_frames=5)
    a = simulate(scene, params)
    b = simulate(scene, params)
    assert np.array_equal(a, b)


@pytest.mark.slow
def test_controls_shape_is_checked(settled_box):
    solver, state, _ = settled_box
    with pytest.raises(ValueError):
        solver.step(state, np.zeros((3, 7)))


def _shear_spread(c: float, substeps: int = 4) -> float:
    """A block with random particle velocities in zero gravity after 10 frames of XSPH ``c``: the spread of vx."""
    from fluidmanip.state import State

    s = 0.006
    pts = lattice([0, 0, 0], [8 * s, 8 * s, 8 * s], s).astype(np.float32)
    v0 = np.random.default_rng(0).normal(scale=0.05, size=pts.shape).astype(np.float32)
    scene = Scene("shear", (), np.zeros((2, 0, 7)), pts, settle_frames=0)
    solver = PBFSolver(replace(PBFParams(), xsph=c, substeps=substeps, gravity=(0.0, 0.0, 0.0)))
    state = State(solver.init(scene).positions, v0, np.zeros((0, 7)), 0)
    for _ in range(10):
        state = solver.step(state, np.zeros((0, 7)))
    return float(np.std(state.velocities[:, 0]))


def test_viscosity_damps_shear():
    """Higher XSPH viscosity removes relative motion faster."""
    assert _shear_spread(0.1) < 0.5 * _shear_spread(0.0)


@pytest.mark.slow
def test_viscosity_per_second_does_not_depend_on_substeps():
    """XSPH is scaled by the substep length: 4 and 8 substeps damp the same shear by nearly the same amount."""
    four, eight = _shear_spread(0.1, 4), _shear_spread(0.1, 8)
    assert eight == pytest.approx(four, rel=0.1)
    assert four < 0.5 * 0.05


@pytest.mark.slow
@pytest.mark.parametrize("drag, mu", [(2.0, 0.0), (1.0, 0.2), (0.0, 0.0)])
def test_wall_friction_is_a_law_per_second(drag, mu):
    """One particle sliding down a 30 degree incline: the speed after 1 s follows
    v = g (sin a - mu cos a) (1 - exp(-k t)) / k at 4 and at 8 substeps alike."""
    from fluidmanip.groundtruth.validation import incline

    rows = [incline(replace(PBFParams(), substeps=sub, friction=drag, coulomb=mu, film_coulomb=0.0)) for sub in (4, 8)]
    for r in rows:
        assert r["speed"] == pytest.approx(r["law"], rel=0.02)
    assert rows[0]["speed"] == pytest.approx(rows[1]["speed"], rel=0.02)


@pytest.mark.slow
def test_a_lone_particle_is_film_and_feels_the_film_coulomb_term():
    from fluidmanip.groundtruth.validation import incline

    held = incline(replace(PBFParams(), film_coulomb=0.6))  # tan 30 deg = 0.577: static
    slides = incline(replace(PBFParams(), film_coulomb=0.3))
    assert held["speed"] < 1e-3 and slides["speed"] == pytest.approx(slides["law"], rel=0.02)
    bulk = incline(replace(PBFParams(), film_coulomb=0.6, film_neighbours=0))  # no particle counts as film
    assert bulk["speed"] > 1.0


def test_no_slip_wall_holds_a_particle_on_an_incline():
    from fluidmanip.groundtruth.validation import incline

    assert incline(replace(PBFParams(), friction=float("inf")))["speed"] < 1e-3


def test_speed_clamp_moves_positions_with_the_clamped_velocity():
    """Free fall past the clamp: the particle falls at exactly max_speed, its stored velocity is the
    one its positions move with, and the solver counts the clamped predictions."""
    params = replace(PBFParams(), max_speed=1.0, substeps=1)
    pts = np.array([[0.0, 0.0, 2.0]], np.float32)
    frames = 20
    scene = Scene("clamp", (), np.zeros((frames, 0, 7)), pts, settle_frames=0)
    solver = PBFSolver(params)
    state = solver.init(scene)
    for t in range(1, frames):
        prev = state
        state = solver.step(state, np.zeros((0, 7)))
    np.testing.assert_allclose((state.positions - prev.positions) * 60.0, [[0.0, 0.0, -1.0]], atol=1e-4)
    np.testing.assert_allclose(state.velocities, [[0.0, 0.0, -1.0]], atol=1e-4)
    assert solver.last_clamped == 1 and solver.clamped_total > 10
    assert PBFParams().max_speed >= 10.0  # above free fall from 5 m: never binds in the catalog's pours


def test_densities_belong_to_the_returned_state(box_container):
    """densities() is computed from the last returned positions (after collisions), also before any step."""
    params = PBFParams()
    scene, _ = box_pool(box_container, 400, 3, 0)
    poses = scene.poses
    solver = PBFSolver(params)
    solver.init(scene)
    before = solver.densities()
    assert before.shape == (400,) and before.min() > 0.4  # a shallow pool: walls and the free surface thin it
    state = solver.step(solver.step(solver.init(scene), poses[1]), poses[2])
    after = solver.densities()
    fresh = PBFSolver(params)
    fresh.init(replace(scene, particles=state.positions))
    np.testing.assert_allclose(after, fresh.densities(), rtol=1e-6)
    assert not np.allclose(after, before)


@pytest.mark.slow
def test_generated_episode_starts_at_rest():
    """A catalog pour held at its first poses: after settling, the liquid neither sinks nor jitters more
    in its first 10 frames than 1.5x its own rest level (the seeding's gaps are closed before frame 0)."""
    from fluidmanip.groundtruth.validation import episode_start

    (row,) = episode_start(PBFParams(), "rotation", episodes=(0,), frames=40)
    assert abs(row["drop_mm"]) < 0.5
    assert row["jitter_ratio"] <= 1.5


@pytest.mark.slow
def test_dam_break_follows_martin_and_moyce():
    """The surge front of a 5.5 cm column (2a high, 5 mm spacing, default settings) stays within 5 % of
    Martin & Moyce (1952) at every tabulated T up to 5."""
    from fluidmanip.groundtruth.validation import dam_break

    ratio = np.asarray(dam_break(PBFParams(spacing=0.005))["ratio"])
    assert np.all(np.abs(ratio - 1.0) <= 0.05), ratio
