"""The crossing projection stops a fast wall from jumping over particles in a learned step."""

import numpy as np
import torch
import trimesh

from fluidmanip.geometry import pose as pose_math
from fluidmanip.graph.build import SceneMeshes
from fluidmanip.projection import project_crossings


def test_fast_wall_does_not_jump_over_particles():
    wall = trimesh.creation.box([0.004, 0.2, 0.2])
    meshes = SceneMeshes.from_arrays([(wall.vertices, wall.faces)], [True], dtype=torch.float64)
    rng = np.random.default_rng(0)
    x = torch.tensor(rng.uniform([0.0, -0.05, -0.05], [0.02, 0.05, 0.05], (100, 3)))
    pose0 = torch.tensor(pose_math.make_pose([-0.01, 0, 0]))[None]
    pose1 = torch.tensor(pose_math.make_pose([0.04, 0, 0]))[None]  # 5 cm in one frame, across every particle
    fixed, n = project_crossings(x, x.clone(), pose0, pose1, meshes, 0.003, slip=False)
    assert n == 100
    np.testing.assert_allclose(fixed[:, 0].numpy(), 0.04 + 0.002 + 0.003, atol=1e-9)  # in front of the wall's +x face
    np.testing.assert_allclose(fixed[:, 1:].numpy(), x[:, 1:].numpy(), atol=1e-9)
    # A wall that does not reach the particles changes nothing.
    near = torch.tensor(pose_math.make_pose([-0.005, 0, 0]))[None]
    same, n = project_crossings(x, x.clone(), pose0, near, meshes, 0.003)
    assert n == 0 and torch.equal(same, x)


def test_slip_projection_keeps_the_tangential_displacement():
    """A particle driven diagonally into a resting wall: slip removes only the normal part of the crossing,
    stop puts it where its path met the face."""
    wall = trimesh.creation.box([0.004, 0.2, 0.2])  # faces at x = +-0.002
    meshes = SceneMeshes.from_arrays([(wall.vertices, wall.faces)], [False], dtype=torch.float64)
    pose = torch.tensor(pose_math.make_pose([0, 0, 0]))[None]
    x0 = torch.tensor([[0.006, 0.0, 0.0]], dtype=torch.float64)
    x1 = torch.tensor([[-0.001, 0.01, -0.005]], dtype=torch.float64)  # 7 mm in, 10 mm along y, -5 mm along z
    slip, n = project_crossings(x0, x1, pose, pose, meshes, 0.003, slip=True)
    assert n == 1
    np.testing.assert_allclose(slip[0].numpy(), [0.005, 0.01, -0.005], atol=1e-12)
    stop, _ = project_crossings(x0, x1, pose, pose, meshes, 0.003, slip=False)
    f = (0.006 - 0.002) / 0.007  # share of the path before the face
    np.testing.assert_allclose(stop[0].numpy(), [0.005, 0.01 * f, -0.005 * f], atol=1e-12)


def test_projection_is_differentiable_in_the_pose():
    wall = trimesh.creation.box([0.004, 0.2, 0.2])
    meshes = SceneMeshes.from_arrays([(wall.vertices, wall.faces)], [True], dtype=torch.float64)
    x = torch.tensor([[0.01, 0.0, 0.0]], dtype=torch.float64)
    pose0 = torch.tensor(pose_math.make_pose([-0.01, 0, 0]))[None]
    pose1 = torch.tensor(pose_math.make_pose([0.04, 0, 0]))[None].requires_grad_(True)
    fixed, _ = project_crossings(x, x.clone(), pose0, pose1, meshes, 0.003)
    (g,) = torch.autograd.grad(fixed[0, 0], pose1)
    np.testing.assert_allclose(g[0, :3].numpy(), [1.0, 0.0, 0.0], atol=1e-9)


def test_crossing_fraction_counts_tunnelling():
    from fluidmanip.evaluation.metrics import crossing_fraction
    from fluidmanip.geometry.query import BodyMesh

    wall = trimesh.creation.box([0.004, 0.2, 0.2])
    body = BodyMesh.from_trimesh(wall)
    x = np.random.default_rng(0).uniform([0.0, -0.05, -0.05], [0.02, 0.05, 0.05], (50, 3))
    poses = np.stack([pose_math.make_pose([-0.01, 0, 0]), pose_math.make_pose([0.04, 0, 0]), pose_math.make_pose([0.045, 0, 0])])[:, None]
    still = np.stack([x, x, x])
    np.testing.assert_allclose(crossing_fraction(still, poses, [body]), [1.0, 0.0])
    assert crossing_fraction(still, poses, [None]).sum() == 0


def test_crossed_walls_marks_each_particle_and_leaks_split_walls_from_floor():
    from fluidmanip.evaluation.metrics import crossed_walls, inside_solids
    from fluidmanip.geometry.query import BodyMesh

    body = BodyMesh.from_trimesh(trimesh.creation.box([0.004, 0.2, 0.2]))
    x = np.array([[0.01, 0.0, 0.05], [-0.05, 0.0, 0.05], [0.01, 0.0, -0.01]])
    # The wall sweeps from x = -0.01 past x = 0.01 in the first step: only particles 0 and 2 are jumped over.
    poses = np.stack([pose_math.make_pose([-0.01, 0, 0]), pose_math.make_pose([0.03, 0, 0])])[:, None]
    crossed = crossed_walls(np.stack([x, x]), poses, [body])
    assert crossed.shape == (1, 3) and crossed[0].tolist() == [True, False, True]
    floor_pose = np.broadcast_to(pose_math.IDENTITY, (1, 7))
    inside = np.array([[-0.01, 0.0, 0.05], [0.05, 0.0, 0.05], [0.05, 0.0, -0.01]])  # in the wall, free, below the floor
    walls, floors = inside_solids(inside[None], np.stack([poses[0, 0], floor_pose[0]])[None], [body, None], [False, True])
    assert walls[0].tolist() == [True, False, False] and floors[0].tolist() == [False, False, True]


def _wall(faces_shift: int = 0, x: float = 0.0):
    """The 4 mm wall (faces at x = +-0.002 about ``x``), its faces listed from ``faces_shift`` on (the crossed face
    takes every index, 0 included, as the shift runs over the faces)."""
    wall = trimesh.creation.box([0.004, 0.2, 0.2])
    return np.asarray(wall.vertices) + [x, 0.0, 0.0], np.roll(np.asarray(wall.faces), faces_shift, axis=0)


def test_slip_is_the_default_and_each_particle_gets_its_own_depth():
    """Two particles driven into a resting wall by different depths: each lands on the offset plane with its own
    tangential motion kept (the default), whatever index the crossed face has."""
    x0 = torch.tensor([[0.006, 0.0, 0.0], [0.010, 0.02, 0.01]], dtype=torch.float64)
    x1 = torch.tensor([[-0.001, 0.01, -0.005], [0.0005, 0.03, 0.0]], dtype=torch.float64)
    expect = np.array([[0.005, 0.01, -0.005], [0.005, 0.03, 0.0]])
    pose = torch.tensor(pose_math.make_pose([0, 0, 0]))[None]
    for shift in range(12):
        meshes = SceneMeshes.from_arrays([_wall(shift)], [False], dtype=torch.float64)
        fixed, n = project_crossings(x0, x1, pose, pose, meshes, 0.003)
        assert n == 2, shift
        np.testing.assert_allclose(fixed.numpy(), expect, atol=1e-12)
        stop, _ = project_crossings(x0, x1, pose, pose, meshes, 0.003, slip=False)
        f = np.array([(0.006 - 0.002) / 0.007, (0.010 - 0.002) / 0.0095])[:, None]  # share of each path before the face
        np.testing.assert_allclose(stop.numpy(), x0.numpy() + f * (x1 - x0).numpy() + [0.003, 0.0, 0.0], atol=1e-12)


def test_every_object_is_checked_and_counted():
    """Three resting walls: the first is crossed by nobody, the second and third by one particle each. Both are put
    back and the count is their sum."""
    meshes = SceneMeshes.from_arrays([_wall(x=0.5), _wall(x=0.0), _wall(x=0.2)], [False] * 3, dtype=torch.float64)
    poses = torch.tensor(np.stack([pose_math.make_pose([0, 0, 0])] * 3))
    x0 = torch.tensor([[0.006, 0.0, 0.0], [0.206, 0.0, 0.0], [0.1, 0.0, 0.0]], dtype=torch.float64)
    x1 = torch.tensor([[-0.001, 0.01, 0.0], [0.199, -0.01, 0.0], [0.1, 0.01, 0.0]], dtype=torch.float64)
    fixed, n = project_crossings(x0, x1, poses, poses, meshes, 0.003)
    assert n == 2
    np.testing.assert_allclose(fixed.numpy(), [[0.005, 0.01, 0.0], [0.205, -0.01, 0.0], [0.1, 0.01, 0.0]], atol=1e-12)


def _tilted_floor():
    """A 20 cm floor slab whose top face is at body z = 0, raised to 5 cm and tilted 0.3 rad about x."""
    slab = trimesh.creation.box([0.2, 0.2, 0.02])
    slab.apply_translation([0, 0, -0.01])
    meshes = SceneMeshes.from_arrays([(slab.vertices, slab.faces)], [False], planes=[True], dtype=torch.float64)
    q = pose_math.make_pose([0.0, 0.0, 0.05], [np.sin(0.15), 0.0, 0.0, np.cos(0.15)])
    return meshes, torch.tensor(q)[None]


def test_a_floor_is_its_whole_top_plane():
    """Beyond the edge of its slab a floor still stops particles (as the leak metric counts them), with the
    tangential motion kept; a particle that was below it already, or stays above it, is left alone."""
    meshes, q = _tilted_floor()
    # Body frame: 1 m from the slab (beyond its 0.1 m half width), 4 mm above the top; falls 10 mm, moves 7 mm along x.
    body0 = torch.tensor([[1.0, 0.3, 0.004], [0.0, 0.0, -0.03], [0.02, 0.0, 0.01]], dtype=torch.float64)
    body1 = torch.tensor([[1.007, 0.3, -0.006], [0.0, 0.0, -0.05], [0.02, 0.0, 0.002]], dtype=torch.float64)
    x0 = torch.tensor(pose_math.apply(q[0].numpy(), body0.numpy()))
    x1 = torch.tensor(pose_math.apply(q[0].numpy(), body1.numpy()))
    fixed, n = project_crossings(x0, x1, q, q, meshes, 0.001, slip=True)
    assert n == 1
    back = pose_math.apply_inverse(q[0].numpy(), fixed.numpy())
    np.testing.assert_allclose(back[0], [1.007, 0.3, 0.001], atol=1e-12)
    np.testing.assert_allclose(fixed[1:].numpy(), x1[1:].numpy(), atol=0)
    stop, _ = project_crossings(x0, x1, q, q, meshes, 0.001, slip=False)
    back = pose_math.apply_inverse(q[0].numpy(), stop.numpy())
    np.testing.assert_allclose(back[0], [1.0 + 0.007 * 0.4, 0.3, 0.001], atol=1e-12)  # 4 of the 10 mm fall were above


def test_floor_projection_passes_gradients_to_positions():
    meshes, q = _tilted_floor()
    x0 = torch.tensor(pose_math.apply(q[0].numpy(), np.array([[1.0, 0.3, 0.004]])))
    x1 = torch.tensor(pose_math.apply(q[0].numpy(), np.array([[1.007, 0.3, -0.006]]))).requires_grad_(True)
    fixed, _ = project_crossings(x0, x1, q, q, meshes, 0.001, slip=True)
    (g,) = torch.autograd.grad(fixed[0].sum(), x1)
    normal = pose_math.apply(q[0].numpy(), np.array([[0.0, 0.0, 1.0]]))[0] - q[0, :3].numpy()
    # Slip keeps the motion in the plane and drops the normal part: the Jacobian is I - n n^T.
    np.testing.assert_allclose(g[0].numpy(), np.ones(3) - normal * normal.sum(), atol=1e-12)


def _flat_floor():
    """A floor slab whose top face is the plane z = 0, at rest at the origin."""
    slab = trimesh.creation.box([0.2, 0.2, 0.02])
    slab.apply_translation([0, 0, -0.01])
    meshes = SceneMeshes.from_arrays([(slab.vertices, slab.faces)], [False], planes=[True], dtype=torch.float64)
    return meshes, torch.tensor(pose_math.make_pose([0, 0, 0]))[None]


def test_the_floor_plane_itself_is_outside():
    """A particle on the top plane is outside: leaving it downwards is a crossing, landing on it is not."""
    meshes, q = _flat_floor()
    x0 = torch.tensor([[0.0, 0.0, 0.0], [0.01, 0.0, 0.003], [0.02, 0.0, 0.003]], dtype=torch.float64)
    x1 = torch.tensor([[0.0, 0.0, -0.002], [0.01, 0.0, 0.0], [0.02, 0.0, 0.001]], dtype=torch.float64)
    fixed, n = project_crossings(x0, x1, q, q, meshes, 0.001)
    assert n == 1
    np.testing.assert_allclose(fixed[0].numpy(), [0.0, 0.0, 0.001], atol=1e-15)
    assert torch.equal(fixed[1:], x1[1:])
    same, n = project_crossings(x0[1:], x1[1:], q, q, meshes, 0.001)
    assert n == 0 and torch.equal(same, x1[1:])


def test_a_floor_and_a_wall_are_both_checked_and_counted():
    meshes, q = _flat_floor()
    wall = trimesh.creation.box([0.004, 0.2, 0.2])
    wall.apply_translation([0.0, 0.0, 0.1])
    both = SceneMeshes.from_arrays([(meshes.vertices[0].numpy(), meshes.faces[0].numpy()), (wall.vertices, wall.faces)],
                                   [False, False], planes=[True, False], dtype=torch.float64)
    poses = torch.cat([q, q], 0)
    x0 = torch.tensor([[0.05, 0.0, 0.004], [0.006, 0.0, 0.1]], dtype=torch.float64)
    x1 = torch.tensor([[0.05, 0.0, -0.003], [-0.001, 0.0, 0.1]], dtype=torch.float64)  # into the floor; into the wall
    fixed, n = project_crossings(x0, x1, poses, poses, both, 0.001)
    assert n == 2
    np.testing.assert_allclose(fixed.numpy(), [[0.05, 0.0, 0.001], [0.003, 0.0, 0.1]], atol=1e-12)
    # The same with the wall listed first: the floor's count adds to the wall's.
    swapped = SceneMeshes.from_arrays([(wall.vertices, wall.faces), (meshes.vertices[0].numpy(), meshes.faces[0].numpy())],
                                      [False, False], planes=[False, True], dtype=torch.float64)
    again, n = project_crossings(x0, x1, poses, poses, swapped, 0.001)
    assert n == 2 and torch.allclose(again, fixed, atol=1e-12)


def _cup():
    """An open box: cavity x, y, z in [0, 0.1], side walls and bottom 4 mm thick."""
    from fluidmanip.groundtruth.validation import open_box

    box = open_box((0.1, 0.1, 0.1), 0.004)
    return SceneMeshes.from_arrays([(box.vertices, box.faces)], [False], dtype=torch.float64)


def test_a_concave_corner_is_put_back_inside_the_cup():
    """A particle 4 mm above the cup's inner bottom and 5 mm from its side wall moves 7 mm out and 5 mm down: it
    meets the side wall first. Moved back in front of the side wall alone it would sit 1 mm under the inner bottom,
    crossing that; the second pass puts it above the bottom too, and the new path crosses nothing."""
    from fluidmanip.geometry.query import crossing_faces

    meshes = _cup()
    pose = torch.tensor(pose_math.make_pose([0, 0, 0]))[None]
    # Particle 0 stays in the middle of the cup, so the later passes check a subset (particle 1 alone).
    x0 = torch.tensor([[0.05, 0.05, 0.05], [0.095, 0.05, 0.004]], dtype=torch.float64)
    x1 = torch.tensor([[0.05, 0.05, 0.049], [0.102, 0.05, -0.001]], dtype=torch.float64)
    one, n1 = project_crossings(x0, x1, pose, pose, meshes, 0.003, passes=1)
    fixed, n = project_crossings(x0, x1, pose, pose, meshes, 0.003)
    assert n == 1 and n1 == 1
    np.testing.assert_allclose(fixed[1].numpy(), [0.097, 0.05, 0.003], atol=1e-9)
    assert torch.equal(fixed[0], x1[0]) and torch.equal(one[0], x1[0])
    assert (crossing_faces(meshes.bodies[0], pose[0], pose[0], x0, fixed) < 0).all()
    # With a single pass the corrected path would still cross the bottom: the particle is carried with the cup.
    np.testing.assert_allclose(one[1].numpy(), x0[1].numpy(), atol=1e-12)


def test_a_moving_cup_carries_what_still_crosses_after_the_last_pass():
    """The same corner on a cup that moves 1 cm along y: with one pass the survivor keeps its place in the cup's
    frame (it moves with the cup), so its body-relative path has no length and crosses nothing."""
    meshes = _cup()
    pose0 = torch.tensor(pose_math.make_pose([0, 0, 0]))[None]
    pose1 = torch.tensor(pose_math.make_pose([0, 0.01, 0]))[None]
    x0 = torch.tensor([[0.095, 0.05, 0.004]], dtype=torch.float64)
    x1 = torch.tensor([[0.102, 0.06, -0.001]], dtype=torch.float64)
    one, _ = project_crossings(x0, x1, pose0, pose1, meshes, 0.003, passes=1)
    np.testing.assert_allclose(one[0].numpy(), [0.095, 0.06, 0.004], atol=1e-12)


def test_what_a_ceiling_pushes_under_a_moving_floor_is_carried_with_the_floor():
    """One pass: a particle rising from the floor's top plane into a low ceiling is put back below it, under the
    floor's top (the offset exceeds the gap); the floor, which moves 1 cm along x, then carries it (its frame-t place
    in the floor's frame). A particle the same pass put back on top of the floor stays where the pass put it."""
    floor, _ = _flat_floor()
    ceiling = trimesh.creation.box([0.04, 0.04, 0.01])
    ceiling.apply_translation([0.5, 0.0, 0.009])  # its underside at z = 0.004, beyond the floor slab's edge
    meshes = SceneMeshes.from_arrays([(floor.vertices[0].numpy(), floor.faces[0].numpy()), (ceiling.vertices, ceiling.faces)],
                                     [False, False], planes=[True, False], dtype=torch.float64)
    still = torch.tensor(pose_math.make_pose([0, 0, 0]))
    moved = torch.tensor(pose_math.make_pose([0.01, 0, 0]))
    pose0, pose1 = torch.stack([still, still]), torch.stack([moved, still])
    x0 = torch.tensor([[0.5, 0.0, 0.0], [0.08, 0.0, 0.002]], dtype=torch.float64)
    x1 = torch.tensor([[0.5, 0.0, 0.0045], [0.09, 0.0, -0.002]], dtype=torch.float64)  # into the ceiling; into the floor
    fixed, n = project_crossings(x0, x1, pose0, pose1, meshes, 0.005, passes=1)
    assert n == 2
    np.testing.assert_allclose(fixed.numpy(), [[0.51, 0.0, 0.0], [0.09, 0.0, 0.005]], atol=1e-12)


def test_the_carried_survivor_is_found_whichever_face_it_crosses_first():
    """The moving cup's survivor, with the cup's faces renumbered so that each face in turn is face 0."""
    from fluidmanip.groundtruth.validation import open_box

    box = open_box((0.1, 0.1, 0.1), 0.004)
    pose0 = torch.tensor(pose_math.make_pose([0, 0, 0]))[None]
    pose1 = torch.tensor(pose_math.make_pose([0, 0.01, 0]))[None]
    x0 = torch.tensor([[0.095, 0.05, 0.004]], dtype=torch.float64)
    x1 = torch.tensor([[0.102, 0.06, -0.001]], dtype=torch.float64)
    for shift in range(len(box.faces)):
        meshes = SceneMeshes.from_arrays([(box.vertices, np.roll(box.faces, shift, axis=0))], [False], dtype=torch.float64)
        one, _ = project_crossings(x0, x1, pose0, pose1, meshes, 0.003, passes=1)
        np.testing.assert_allclose(one[0].numpy(), [0.095, 0.06, 0.004], atol=1e-12)
