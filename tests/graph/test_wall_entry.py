"""wall_entry: a particle past the middle of a thin wall meets it at the face its path entered through."""

import numpy as np
import pytest
import torch
import trimesh

from fluidmanip.geometry import pose
from fluidmanip.graph.build import SceneMeshes, build_graph

S = 0.006
PLATE = trimesh.creation.box([0.2, 0.2, 0.003])  # 3 mm thick, faces at z = +-1.5 mm


def _edges(z_path, entry, moving_plate=False):
    """ol features by particle of one particle following ``z_path`` (6 heights, oldest first, mm) over the plate."""
    meshes = SceneMeshes.from_arrays([(PLATE.vertices, PLATE.faces)], [True], dtype=torch.float64)
    x = torch.zeros((6, 1, 3), dtype=torch.float64)
    x[:, 0, 2] = torch.tensor(z_path, dtype=torch.float64) * 1e-3
    shift = np.linspace(0.0, 0.01, 6) if moving_plate else np.zeros(6)  # the plate slides along x, frames t-4 .. t+1
    u = torch.tensor(np.stack([pose.make_pose([s, 0.0, 0.0]) for s in shift])[:, None])
    if moving_plate:
        x[:, 0, 0] = torch.tensor(np.r_[shift[0], shift[:-1]])  # the particle rides with the plate
    g = build_graph(x, u, meshes, 1.5 * S, 2.4 * S, invariant=True, signed_walls=True, wall_entry=entry)
    r, _, f = g.edges["ol"]
    assert r.tolist() == [0]
    return f[0]


@pytest.mark.parametrize("moving_plate", [False, True])
def test_a_particle_past_the_middle_meets_the_face_it_entered_through(moving_plate):
    path = [4.0, 3.5, 3.0, 2.0, 0.5, -0.8]  # in through the top face (z = 1.5 mm), now 0.7 mm from the bottom face
    plain, entry = _edges(path, False, moving_plate), _edges(path, True, moving_plate)
    torch.testing.assert_close(plain[-1], torch.tensor(-0.0007, dtype=torch.float64))  # nearest: the bottom face
    assert float(plain[2]) < 0  # c - p points down, out through the far side
    torch.testing.assert_close(entry[-1], torch.tensor(-0.0023, dtype=torch.float64))  # 2.3 mm below the top face
    torch.testing.assert_close(entry[:3], torch.tensor([0.0, 0.0, 0.0023], dtype=torch.float64))  # the way back up


def test_shallow_or_long_inside_particles_keep_their_nearest_face():
    shallow = [4.0, 3.5, 3.0, 2.5, 2.0, 1.0]  # 0.5 mm inside, nearest face = entry face
    torch.testing.assert_close(_edges(shallow, True), _edges(shallow, False))
    stuck = [-0.8] * 6  # inside for the whole history: no crossing to go by
    torch.testing.assert_close(_edges(stuck, True), _edges(stuck, False))
    outside = [4.0, 3.5, 3.0, 2.5, 2.0, 1.8]
    torch.testing.assert_close(_edges(outside, True), _edges(outside, False))


def test_the_entry_point_is_differentiable_in_the_position():
    meshes = SceneMeshes.from_arrays([(PLATE.vertices, PLATE.faces)], [True], dtype=torch.float64)
    x = torch.zeros((6, 1, 3), dtype=torch.float64)
    x[:, 0, 2] = torch.tensor([4.0, 3.5, 3.0, 2.0, 0.5, -0.8], dtype=torch.float64) * 1e-3
    x.requires_grad_(True)
    u = torch.tensor(np.broadcast_to(pose.make_pose([0, 0, 0]), (6, 1, 7)).copy())
    g = build_graph(x, u, meshes, 1.5 * S, 2.4 * S, invariant=True, signed_walls=True, wall_entry=True)
    g.edges["ol"][2][0, -1].backward()
    torch.testing.assert_close(x.grad[-1, 0], torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64))  # d(-depth)/dz
