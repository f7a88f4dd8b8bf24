"""Trajectory metrics on hand-computed cases: the Chamfer distance, position error, leaks and crossings."""

import numpy as np
import pytest
import trimesh

from fluidmanip.evaluation.metrics import (chamfer, chamfer_curve, crossed_walls, crossing_fraction, inside_solids,
                                           leak_fraction, neighbour_density, position_mse, poured_fraction)
from fluidmanip.geometry import pose
from fluidmanip.geometry.query import BodyMesh


def test_chamfer_is_the_mean_of_both_directed_mean_distances():
    a = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
    b = np.array([[0.0, 0.0, 0.0], [0.0, 3.0, 4.0]])
    # a -> b: 0, 1, 4 (mean 5/3); b -> a: 0, 5 (mean 5/2); Euclidean, not squared.
    assert chamfer(a, b) == pytest.approx(0.5 * (5 / 3 + 5 / 2), abs=1e-12)
    assert chamfer(b, a) == pytest.approx(chamfer(a, b), abs=1e-12)
    assert chamfer(a, a) == 0.0
    assert chamfer(np.array([[0.0, 0.0, 0.0]]), np.array([[3.0, 4.0, 0.0]])) == pytest.approx(5.0)
    assert np.isnan(chamfer(np.zeros((0, 3)), b)) and np.isnan(chamfer(a, np.zeros((0, 3))))
    # float32 input is measured in float64
    f = np.array([[0.1, 0.2, 0.3]], np.float32)
    assert chamfer(f, np.zeros((1, 3))) == pytest.approx(float(np.linalg.norm(f.astype(np.float64))), rel=1e-12)


def test_chamfer_curve_scores_each_frame():
    true = np.zeros((3, 2, 3))
    pred = true.copy()
    pred[1, :, 0] = 0.5
    pred[2, 0, 2] = 2.0
    np.testing.assert_allclose(chamfer_curve(pred, true), [0.0, 0.5, 0.5 * (1.0 + 0.0)])
    assert chamfer_curve(pred, true).shape == (3,)


def test_position_mse_pairs_particle_i_with_particle_i():
    true = np.full((3, 2, 3), 0.5)
    pred = true.copy()
    pred[1, 1] += [1.0, 2.0, 2.0]  # |d|^2 = 9 for one of two particles
    pred[2] -= 1.0  # |d|^2 = 3 for both
    mse = position_mse(pred, true)
    assert mse.shape == (3,)
    np.testing.assert_allclose(mse, [0.0, 4.5, 3.0], rtol=1e-12)
    # float32 trajectories are compared in float64
    p32, t32 = np.array([[[0.1, 0.2, 0.3]]], np.float32), np.zeros((1, 1, 3), np.float32)
    assert position_mse(p32, t32)[0] == pytest.approx(float(np.sum(p32.astype(np.float64) ** 2)), rel=1e-15)
    swapped = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    assert position_mse(swapped[:, ::-1], swapped)[0] == pytest.approx(1.0)  # the same set, other order: not 0


def _wall_body(faces_shift: int = 0) -> BodyMesh:
    wall = trimesh.creation.box([0.004, 0.2, 0.2])
    return BodyMesh.from_trimesh(trimesh.Trimesh(wall.vertices, np.roll(wall.faces, faces_shift, axis=0), process=False))


def test_inside_solids_and_leak_fraction_combine_every_object():
    """Two walls and two floors: a particle inside either wall or below either floor leaks; one just outside a wall
    or exactly on a floor does not."""
    body = _wall_body()
    walls_at = [pose.make_pose([0.0, 0, 0]), pose.make_pose([0.1, 0, 0])]
    floors_at = [pose.make_pose([0, 0, 0.0]), pose.make_pose([0, 0, -0.05])]
    poses = np.stack([walls_at[0], floors_at[0], walls_at[1], floors_at[1]])[None]
    x = np.array([[0.001, 0.0, 0.05],   # inside the first wall
                  [0.101, 0.0, 0.05],   # inside the second wall
                  [0.003, 0.0, 0.05],   # 1 mm outside the first wall
                  [0.05, 0.0, 0.0],     # exactly on the first floor
                  [0.05, 0.0, -0.01],   # below the first floor only
                  [0.05, 0.0, 0.05]])   # free
    walls, floors = inside_solids(x[None], poses, [body, None, body, None], [False, True, False, True])
    assert walls[0].tolist() == [True, True, False, False, False, False]
    assert floors[0].tolist() == [False, False, False, False, True, False]
    leak = leak_fraction(np.stack([x, x + [0.0, 0.0, 0.2]]), np.concatenate([poses, poses]), [body, None, body, None],
                         [False, True, False, True])
    assert leak.shape == (2,)
    np.testing.assert_allclose(leak, [3 / 6, 0.0])  # lifted 20 cm, every particle is free
    # The second floor is lower: a particle between the two floors is below the first one only.
    walls2, floors2 = inside_solids(x[None], poses[:, [0, 3, 2, 1]], [body, None, body, None], [False, True, False, True])
    assert floors2[0].tolist() == floors[0].tolist() and walls2[0].tolist() == walls[0].tolist()


def test_crossed_walls_checks_every_object_whatever_face_is_crossed():
    x = np.array([[0.01, 0.0, 0.05], [0.11, 0.0, 0.05], [0.3, 0.0, 0.05]])
    for shift in range(12):
        body = _wall_body(shift)
        # Wall 0 sweeps from -0.01 past particle 0; wall 1 sweeps past particle 1; neither reaches particle 2.
        poses = np.stack([np.stack([pose.make_pose([-0.01, 0, 0]), pose.make_pose([0.09, 0, 0])]),
                          np.stack([pose.make_pose([0.03, 0, 0]), pose.make_pose([0.13, 0, 0])])])
        crossed = crossed_walls(np.stack([x, x]), poses, [body, body])
        assert crossed.shape == (1, 3) and crossed[0].tolist() == [True, True, False], shift
        np.testing.assert_allclose(crossing_fraction(np.stack([x, x]), poses, [body, body]), [2 / 3])
        # Only the second object (the first skipped, as floor planes are): particle 0's crossing is not counted.
        assert crossed_walls(np.stack([x, x]), poses, [None, body])[0].tolist() == [False, True, False]


def test_a_single_frame_has_no_steps():
    body = _wall_body()
    out = crossed_walls(np.zeros((1, 4, 3)), np.stack([pose.make_pose([0, 0, 0])])[None], [body])
    assert out.shape == (0, 4) and out.dtype == bool
    assert crossing_fraction(np.zeros((1, 4, 3)), np.stack([pose.make_pose([0, 0, 0])])[None], [body]).shape == (0,)


def test_neighbour_density_counts_the_other_particles_within_the_radius():
    x = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.5, 0.0, 0.0]])
    # Particles 0, 1, 2 see two others within 15 mm (1-2 is 14.1 mm apart), particle 3 none: (2 + 2 + 2 + 0) / 4.
    np.testing.assert_allclose(neighbour_density(x[None], 0.015), [1.5])
    np.testing.assert_allclose(neighbour_density(x[None], 0.0125), [1.0])  # 1-2 now out of range: (2 + 1 + 1) / 4


def test_poured_fraction_uses_the_box_of_each_axis():
    """The bounding box is per axis: a particle beyond the box in x but within the box's largest extent, or below its
    bottom but above its lowest coordinate on another axis, is outside."""
    verts = np.array([[-0.05, -0.05, 0.0], [0.05, 0.05, 0.1]])
    x = np.array([[0.07, 0.0, 0.05], [0.0, 0.0, -0.03], [0.0, 0.0, 0.05], [0.0, 0.07, 0.09]])
    np.testing.assert_allclose(poured_fraction(x[None], pose.make_pose([0, 0, 0])[None], verts), [0.75])
