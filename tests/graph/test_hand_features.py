"""Graph features of a tiny scene, computed by hand: values and signs, not only counts.

Scene: a 10 cm box (faces at +-5 cm in its body frame) translating along +x by 1, 2, 3, 4, 5 mm in the five
steps of the pose window, and a 2 cm cube 0.5 m away spinning about z by 0.01 .. 0.05 rad per step. Four
particles at frame t: three on a line 5 mm apart in front of the box's +x face, one far away. Every particle
has its own velocity per step, so the order of the history (newest first) and the sign of every difference
show in the features.
"""

import numpy as np
import pytest
import torch
import trimesh

from fluidmanip.geometry import pose as pose_math
from fluidmanip.graph.build import SceneMeshes, build_graph

F64 = torch.float64
BOX_STEPS = np.array([0.001, 0.002, 0.003, 0.004, 0.005])  # box displacement along +x per step, oldest first
SPIN_STEPS = np.array([0.01, 0.02, 0.03, 0.04, 0.05])  # cube rotation about z per step (rad), oldest first
CUBE_AT = np.array([0.5, 0.0, 0.0])
X_T = np.array([[0.071, 0.01, 0.02], [0.076, 0.01, 0.02], [0.081, 0.01, 0.02], [0.3, 0.2, 0.0]])  # particles at t
R_LIQUID, R_OBJECT = 0.0055, 0.0125


def particle_velocity(i, j):
    """Velocity (m / frame) of particle ``i`` over step ``j`` (0 = oldest of the five)."""
    return np.array([1e-4 * (j + 1), -2e-4 * (i + 1), 3e-5 * (i + 1) * (j + 1)])


def rot_z(a):
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def tiny():
    box = trimesh.creation.box([0.1, 0.1, 0.1])
    cube = trimesh.creation.box([0.02, 0.02, 0.02])
    meshes = SceneMeshes.from_arrays([(box.vertices, box.faces), (cube.vertices, cube.faces)], [True, False], dtype=F64)
    # Positions at frames t-5 .. t: walk back from frame t by each step's velocity.
    x = np.empty((6, 4, 3))
    x[5] = X_T
    for j in range(4, -1, -1):
        x[j] = x[j + 1] - np.stack([particle_velocity(i, j) for i in range(4)])
    box_x = np.concatenate([[0.0], np.cumsum(BOX_STEPS)])  # frames t-4 .. t+1
    spin = np.concatenate([[0.0], np.cumsum(SPIN_STEPS)])
    poses = np.stack([np.stack([pose_math.make_pose([box_x[k], 0.0, 0.0]),
                                pose_math.make_pose(CUBE_AT, pose_math.quat_from_axis_angle([0, 0, 1], spin[k]))]) for k in range(6)])
    return torch.tensor(x, dtype=F64), torch.tensor(poses, dtype=F64), meshes, box, cube, spin


def test_liquid_nodes_are_velocities_newest_first(tiny):
    x, u, meshes, *_ = tiny
    g = build_graph(x, u, meshes, R_LIQUID, R_OBJECT)
    expected = np.stack([np.concatenate([particle_velocity(i, j) for j in range(4, -1, -1)]) for i in range(4)])
    np.testing.assert_allclose(g.nodes["liquid"].numpy(), expected, rtol=0, atol=1e-12)


def test_liquid_edges_point_from_receiver_to_sender(tiny):
    x, u, meshes, *_ = tiny
    r, s, f = build_graph(x, u, meshes, R_LIQUID, R_OBJECT).edges["ll"]
    got = {(int(a), int(b)): row for a, b, row in zip(r, s, f.numpy())}
    assert sorted(got) == [(0, 1), (1, 0), (1, 2), (2, 1)]
    # Sender minus receiver: the sender 5 mm further along +x gives +5 mm.
    for (rec, snd), sign in {(0, 1): 1, (1, 2): 1, (1, 0): -1, (2, 1): -1}.items():
        np.testing.assert_allclose(got[(rec, snd)], [sign * 0.005, 0.0, 0.0, 0.005], rtol=0, atol=1e-12)


def test_object_liquid_edges_hold_the_closest_surface_point(tiny):
    x, u, meshes, *_ = tiny
    r, s, f = build_graph(x, u, meshes, R_LIQUID, R_OBJECT).edges["ol"]
    assert r.tolist() == [0, 1] and s.tolist() == [0, 0]  # 6 and 11 mm from the face; 16 mm is beyond 12.5 mm
    # The box's +x face at t+1 lies at x = 0.05 + 0.015; its centre of mass at (0.015, 0, 0).
    c = np.array([0.065, 0.01, 0.02])
    com = np.array([0.015, 0.0, 0.0])
    for row, p in zip(f.numpy(), X_T[:2]):
        np.testing.assert_allclose(row[:3], c - p, rtol=0, atol=1e-12)  # negative x: the wall is behind (-x)
        np.testing.assert_allclose(row[3:6], c - com, rtol=0, atol=1e-12)
        np.testing.assert_allclose(row[6:], [np.linalg.norm(c - p), np.linalg.norm(c - com)], rtol=0, atol=1e-12)


def test_surface_velocity_is_relative_to_the_particle(tiny):
    x, u, meshes, *_ = tiny
    f = build_graph(x, u, meshes, R_LIQUID, R_OBJECT, surface_velocity=True).edges["ol"][2].numpy()
    assert f.shape == (2, 11)
    for i in range(2):
        # The surface point moved +5 mm in the last step; the particle by its own last velocity.
        np.testing.assert_allclose(f[i, 8:], np.array([0.005, 0.0, 0.0]) - particle_velocity(i, 4), rtol=0, atol=1e-12)


def test_object_nodes_hold_linear_and_angular_velocities_newest_first(tiny):
    x, u, meshes, *_ = tiny
    o = build_graph(x, u, meshes, R_LIQUID, R_OBJECT).nodes["object"].numpy()
    assert o.shape == (2, 32)
    box = np.concatenate([np.r_[d, 0.0, 0.0, 0.0, 0.0, 0.0] for d in BOX_STEPS[::-1]] + [[1.0, 0.0]])
    cube = np.concatenate([np.r_[0.0, 0.0, 0.0, 0.0, 0.0, w] for w in SPIN_STEPS[::-1]] + [[0.0, 1.0]])
    np.testing.assert_allclose(o[0], box, rtol=0, atol=1e-12)  # kinematic: [1, 0]
    np.testing.assert_allclose(o[1], cube, rtol=0, atol=1e-9)  # static type: [0, 1]


def test_mesh_nodes_and_object_mesh_edges(tiny):
    x, u, meshes, box, cube, spin = tiny
    g = build_graph(x, u, meshes, R_LIQUID, R_OBJECT)
    nb, nc = len(box.vertices), len(cube.vertices)
    m = g.nodes["mesh"].numpy()
    assert m.shape == (nb + nc, 17)
    box_rows = np.concatenate([np.r_[d, 0.0, 0.0] for d in BOX_STEPS[::-1]] + [[1.0, 0.0]])
    np.testing.assert_allclose(m[:nb], np.broadcast_to(box_rows, (nb, 17)), rtol=0, atol=1e-12)
    # A spinning cube's vertices move along chords: R(a_{k+1}) v - R(a_k) v, newest step first.
    chords = [cube.vertices @ (rot_z(spin[k + 1]) - rot_z(spin[k])).T for k in range(4, -1, -1)]
    np.testing.assert_allclose(m[nb:, :15], np.concatenate(chords, 1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(m[nb:, 15:], np.broadcast_to([0.0, 1.0], (nc, 2)), rtol=0, atol=0)
    # om: object -> vertex, feature vertex minus the object's centre (at t+1); mo: the reverse, negated.
    rel = np.concatenate([box.vertices, cube.vertices @ rot_z(spin[5]).T])
    r, s, f = g.edges["om"]
    assert r.tolist() == list(range(nb + nc)) and s.tolist() == [0] * nb + [1] * nc
    np.testing.assert_allclose(f.numpy(), np.c_[rel, np.linalg.norm(rel, axis=1)], rtol=0, atol=1e-12)
    r, s, f = g.edges["mo"]
    assert r.tolist() == [0] * nb + [1] * nc and s.tolist() == list(range(nb + nc))
    np.testing.assert_allclose(f.numpy(), np.c_[-rel, np.linalg.norm(rel, axis=1)], rtol=0, atol=1e-12)


def test_invariant_features_are_accelerations_and_relative_velocities(tiny):
    x, u, meshes, *_ = tiny
    gravity = torch.tensor([0.0, 0.0, -1e-5], dtype=F64)
    g = build_graph(x, u, meshes, R_LIQUID, R_OBJECT, invariant=True, gravity=gravity)
    acc = [np.concatenate([particle_velocity(i, j + 1) - particle_velocity(i, j) - gravity.numpy() for j in range(3, -1, -1)])
           for i in range(4)]
    np.testing.assert_allclose(g.nodes["liquid"].numpy(), np.stack(acc), rtol=0, atol=1e-12)
    r, s, f = g.edges["ll"]
    for a, b, row in zip(r.tolist(), s.tolist(), f.numpy()):
        np.testing.assert_allclose(row[:3], X_T[b] - X_T[a], rtol=0, atol=1e-12)
        np.testing.assert_allclose(row[4:], particle_velocity(b, 4) - particle_velocity(a, 4), rtol=0, atol=1e-12)
    # Geometry at the objects' poses at t (face at 0.060): particles 0 and 1 at 11 and 16 mm -> only particle 0.
    r, s, f = g.edges["ol"]
    assert r.tolist() == [0]
    np.testing.assert_allclose(f[0, :3].numpy(), [0.060 - 0.071, 0.0, 0.0], rtol=0, atol=1e-12)
    # The coming displacement of the surface point (+5 mm) relative to the particle's last one.
    np.testing.assert_allclose(f[0, 8:].numpy(), np.array([0.005, 0.0, 0.0]) - particle_velocity(0, 4), rtol=0, atol=1e-12)


def test_signed_walls_and_density_feature(tiny):
    x, u, meshes, *_ = tiny
    inside = x.clone()
    inside[-1, 0] = torch.tensor([0.062, 0.01, 0.02], dtype=F64)  # 3 mm inside the box's +x face (at 0.065)
    f = build_graph(inside, u, meshes, R_LIQUID, R_OBJECT, signed_walls=True).edges["ol"][2].numpy()
    np.testing.assert_allclose(f[:, -1], [-0.003, 0.011], rtol=0, atol=1e-12)
    # Density: 1 (self) + (1 - d^2 / r^2)^3 per neighbour, over the rest density, minus 1.
    w = (1.0 - (0.005 / R_LIQUID) ** 2) ** 3
    rho = np.array([1 + w, 1 + 2 * w, 1 + w, 1.0])
    d = build_graph(x, u, meshes, R_LIQUID, R_OBJECT, density_rest=2.0).nodes["liquid"][:, -1].numpy()
    np.testing.assert_allclose(d, rho / 2.0 - 1.0, rtol=0, atol=1e-12)
