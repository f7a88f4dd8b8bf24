"""Each trivial predictor against a hand-made case: an open box that moves, particles inside and outside it, a floor."""

import numpy as np
import pytest
import torch
import trimesh

from fluidmanip.geometry import pose
from fluidmanip.scenes.scene import ObjectType, Scene, SceneObject
from fluidmanip.trivial.predictors import Ballistic, Carried, Static

DT = 1.0 / 60.0
G = 9.81


def _obj(name, mesh, kinematic=False, plane=False):
    return SceneObject(name, name, np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.int32),
                       ObjectType.KINEMATIC if kinematic else ObjectType.STATIONARY, plane)


@pytest.fixture
def scene(box_container):
    """Floor plane, the open 10 cm box lifted to z = 0.2 m and then translated and turned; two particles in the
    box's cavity, one beside it, one high above the floor."""
    floor = trimesh.creation.box([1.0, 1.0, 0.02])
    floor.apply_translation([0, 0, -0.01])
    frames = 20
    poses = np.zeros((frames, 2, 7))
    poses[:, 0] = pose.IDENTITY
    for t in range(frames):
        q = pose.quat_from_rotvec(np.array([0.0, 0.05 * t, 0.02 * t]))
        poses[t, 1] = pose.make_pose([0.01 * t, -0.004 * t, 0.2 + 0.003 * t], q)
    particles = np.array([[0.0, 0.0, 0.23], [0.02, -0.01, 0.25], [0.3, 0.0, 0.25], [-0.3, 0.1, 0.6]], np.float32)
    return Scene("hand-made", (_obj("floor", floor, plane=True), _obj("box", box_container, kinematic=True)), poses,
                 particles, DT, settle_frames=0)


def _run(sim, scene):
    state = sim.init(scene)
    out = [state.positions.numpy().astype(np.float64)]
    for t in range(1, scene.frames):
        state = sim.step(state, scene.poses[t])
        out.append(state.positions.numpy().astype(np.float64))
    return np.stack(out)


def test_static_keeps_every_particle_where_it_starts(scene):
    traj = _run(Static(DT), scene)
    np.testing.assert_array_equal(traj, np.broadcast_to(traj[0], traj.shape))
    np.testing.assert_allclose(traj[0], scene.particles, atol=0)


def test_carried_moves_the_contained_liquid_rigidly_and_leaves_the_rest(scene):
    traj = _run(Carried(DT), scene)
    inside = [0, 1]  # in the cavity; 2 is beside the box, 3 above everything
    body = pose.apply_inverse(scene.poses[0, 1], scene.particles[inside].astype(np.float64))
    for t in range(scene.frames):
        # float32 positions of points ~0.3 m from the origin: rounding below 1e-7 m.
        np.testing.assert_allclose(traj[t, inside], pose.apply(scene.poses[t, 1], body), atol=1e-6)
    np.testing.assert_array_equal(traj[:, 2:], np.broadcast_to(traj[0, 2:], traj[:, 2:].shape))
    assert np.linalg.norm(traj[-1, 0] - traj[0, 0]) > 0.05  # it did move: the test would pass on a static predictor otherwise


def test_ballistic_falls_freely_through_the_box_and_stops_on_the_floor(scene):
    clearance = 0.003
    traj = _run(Ballistic(DT, (0.0, 0.0, -G), clearance), scene)
    n = np.arange(scene.frames)
    # Semi-implicit Euler from rest: z_n = z_0 - g dt^2 n (n + 1) / 2, until the floor (z = clearance) stops it.
    fall = G * DT**2 * n * (n + 1) / 2
    for i in range(4):
        expected = np.maximum(scene.particles[i, 2] - fall, clearance)
        np.testing.assert_allclose(traj[:, i, 2], expected, atol=1e-6)  # float32 metres
        np.testing.assert_allclose(traj[:, i, :2], np.broadcast_to(scene.particles[i, :2], (scene.frames, 2)), atol=1e-7)
    assert traj[-1, 0, 2] == pytest.approx(clearance, abs=1e-7)  # the box's bottom did not hold it: containers ignored
    assert traj[-1, 3, 2] > 0.05 and traj[-1, 3, 2] < traj[-2, 3, 2]  # the high particle is still falling


def test_ballistic_keeps_the_start_velocity_of_the_history():
    sim = Ballistic(DT, (0.0, 0.0, -G), 0.003)
    sim.set_meshes([(np.zeros((3, 3)), np.zeros((1, 3), np.int64))], [False], [True])
    x1 = torch.tensor([[0.0, 0.0, 1.0]])
    x0 = x1 - torch.tensor([[0.01, 0.0, 0.0]])  # 1 cm per frame along x
    state = sim.init_from(torch.stack([x0, x1]), np.asarray([[pose.IDENTITY]]), 5)
    assert state.velocities[0, 0].item() == pytest.approx(0.6, rel=1e-5)  # m/s
    for _ in range(10):
        state = sim.step(state, np.asarray([pose.IDENTITY]))
    assert state.frame == 15
    assert state.positions[0, 0].item() == pytest.approx(0.10, abs=1e-6)  # 10 steps of 1 cm


def test_controls_of_the_wrong_shape_are_refused(scene):
    sim = Static(DT)
    state = sim.init(scene)
    with pytest.raises(ValueError, match="controls must have shape"):
        sim.step(state, scene.poses[1, :1])
