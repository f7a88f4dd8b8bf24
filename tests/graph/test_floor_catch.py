"""``floor_catch``: a particle below a floor's top face keeps an edge to the floor whatever its depth.

Scene: a floor slab 1 m wide and 2 cm thick whose top face is its body z = 0, posed raised by 0.2 m and tilted
0.1 rad about x (so the top face's normal is not the world z). Particles in the floor's body frame: 3 mm below
the top (inside the contact band), 0.5 m below it (past the slab: the mesh query finds nothing there), 0.3 m
above it, and 5 cm below it. Values are checked against the projection onto the posed top face, by hand.
"""

import numpy as np
import pytest
import torch
import trimesh

from fluidmanip.geometry import pose as pose_math
from fluidmanip.graph.build import SceneMeshes, build_graph

F64 = torch.float64
R_LIQUID, R_OBJECT = 0.0055, 0.0125
BODY_X = np.array([[0.0, 0.0, -0.003], [0.1, 0.05, -0.5], [0.0, 0.2, 0.3], [-0.2, 0.0, -0.05]])  # floor body frame, at t
STEP = np.array([0.0, 0.001, -0.02])  # every particle's world displacement per frame (falling fast)


@pytest.fixture(scope="module")
def floor_scene():
    slab = trimesh.creation.box([1.0, 1.0, 0.02])
    slab.apply_translation([0.0, 0.0, -0.01])  # top face at body z = 0
    pose = pose_math.make_pose([0.0, 0.0, 0.2], pose_math.quat_from_axis_angle([1, 0, 0], 0.1))
    x_t = pose_math.apply(pose, BODY_X)
    x = np.stack([x_t - (5 - j) * STEP for j in range(6)])  # frames t-5 .. t
    poses = np.repeat(pose[None, None], 6, 0)
    planes = SceneMeshes.from_arrays([(slab.vertices, slab.faces)], [False], dtype=F64, planes=[True])
    solid = SceneMeshes.from_arrays([(slab.vertices, slab.faces)], [False], dtype=F64, planes=[False])
    normal = pose_math.apply(pose, np.array([0.0, 0.0, 1.0])) - pose[:3]
    com = pose_math.apply(pose, np.array([0.0, 0.0, -0.01]))
    return torch.tensor(x), torch.tensor(poses), planes, solid, normal, com, x_t


def edges(g):
    r, s, f = g.edges["ol"]
    return {int(a): row for a, row in zip(r, f.numpy())}


def test_a_deep_particle_is_caught_with_capped_geometry(floor_scene):
    x, u, planes, _, normal, com, x_t = floor_scene
    plain = edges(build_graph(x, u, planes, R_LIQUID, R_OBJECT, signed_walls=True))
    caught = edges(build_graph(x, u, planes, R_LIQUID, R_OBJECT, signed_walls=True, floor_catch=True))
    assert sorted(plain) == [0]  # only the particle in the contact band
    assert sorted(caught) == [0, 1, 3]  # every particle below the top face, none above it
    np.testing.assert_allclose(caught[0], plain[0], rtol=0, atol=1e-12)  # a band contact is not doubled or changed
    for i in (1, 3):
        depth = -BODY_X[i, 2]
        c = x_t[i] + depth * normal  # the projection onto the top face
        offset = min(depth, R_OBJECT) * normal  # capped: 0.5 m and 5 cm both read as 12.5 mm
        row = caught[i]
        np.testing.assert_allclose(row[:3], offset, rtol=0, atol=1e-12)
        np.testing.assert_allclose(row[3:6], c - com, rtol=0, atol=1e-12)
        np.testing.assert_allclose(row[6:8], [R_OBJECT, np.linalg.norm(c - com)], rtol=0, atol=1e-12)
        assert row[-1] == pytest.approx(-R_OBJECT)  # signed distance: inside, at the cap


def test_invariant_edges_carry_the_particles_own_fall(floor_scene):
    x, u, planes, *_ = floor_scene
    caught = edges(build_graph(x, u, planes, R_LIQUID, R_OBJECT, invariant=True, floor_catch=True))
    # A static floor: the coming surface displacement relative to the particle is minus its last step.
    np.testing.assert_allclose(caught[1][8:11], -STEP, rtol=0, atol=1e-12)


def test_only_planes_catch(floor_scene):
    x, u, _, solid, *_ = floor_scene
    # The same slab as an ordinary solid: no edge beyond the contact band, whatever the option says.
    assert sorted(edges(build_graph(x, u, solid, R_LIQUID, R_OBJECT, floor_catch=True))) == [0]


def test_caught_edges_pass_gradients_to_positions(floor_scene):
    x, u, planes, *_ = floor_scene
    x = x.clone().requires_grad_(True)
    r, _, f = build_graph(x, u, planes, R_LIQUID, R_OBJECT, floor_catch=True).edges["ol"]
    row = int(torch.nonzero(r == 1)[0])
    # c - com moves with the particle along the face: its gradient with respect to x_t is the tangent projector.
    f[row, 3:6].sum().backward()
    assert x.grad[-1, 1].abs().sum() > 0


def test_the_option_reaches_the_graph_settings_and_refuses_baselines(tmp_path):
    from fluidmanip.errors import ConfigError
    from fluidmanip.training.train import settings_for
    from fluidmanip.training.train_config import TrainConfig

    assert settings_for(TrainConfig(train=("a.h5",), floor_catch=True), 0.006).floor_catch
    assert not settings_for(TrainConfig(train=("a.h5",)), 0.006).floor_catch
    with pytest.raises(ConfigError, match="floor_catch"):
        settings_for(TrainConfig(train=("a.h5",), model="gns", floor_catch=True), 0.006)
