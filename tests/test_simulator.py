"""The learned simulator's contract on hand-made cases: the state it starts from and steps to, the graph its settings
ask for, given gravity, the crossing projection, and the history it makes up for a scene with velocities."""

import numpy as np
import pytest
import torch
import trimesh

from fluidmanip.geometry import pose as pose_math
from fluidmanip.graph.build import HISTORY, SceneMeshes, build_graph
from fluidmanip.models.mlp import Normalizer
from fluidmanip.simulator import GraphSettings, LearnedSimulator, advance, gravity_tensor, make_graph, prepare_meshes

S = GraphSettings(0.009, 0.0144)


class Coast(torch.nn.Module):
    """Zero acceleration, given normalized by statistics of its own (the simulator de-normalizes it); ``dtype`` sets
    the simulator's precision."""

    def __init__(self, dtype=torch.float32):
        super().__init__()
        self.target = Normalizer(3)
        self.target.set(torch.tensor([1e-4, -2e-4, 3e-4]), torch.tensor([1e-3, 2e-3, 3e-3]))
        self.w = torch.nn.Parameter(torch.zeros((), dtype=dtype))

    def forward(self, g):
        return self.target(torch.zeros((g.num_liquid, 3))) + 0.0 * self.w


def _wall():
    wall = trimesh.creation.box([0.004, 0.2, 0.2])
    return [(wall.vertices, wall.faces)]


def _history(n=4, seed=0):
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(0.05, 0.08, (n, 3))
    v = rng.normal(scale=1e-3, size=(n, 3))
    a = rng.normal(scale=1e-4, size=(n, 3))
    t = np.arange(HISTORY + 1)[:, None, None]
    return x0 + t * v + 0.5 * t * t * a  # [H + 1, N, 3]


def _poses(q=1, frames=HISTORY):
    return np.stack([np.stack([pose_math.make_pose([0.001 * t, 0.0, 0.0])] * q) for t in range(frames)])


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_init_from_and_step(dtype):
    sim = LearnedSimulator(Coast(dtype), S)
    sim.set_meshes(_wall(), [True])
    x, u = _history(), _poses()
    state = sim.init_from(x, u)
    assert state.frame == 0 and sim.init_from(x, u, 7).frame == 7
    assert state.history.dtype == dtype and state.pose_history.dtype == dtype
    np.testing.assert_allclose(state.positions.numpy(), x[-1], rtol=1e-6)
    np.testing.assert_allclose(state.velocities.numpy(), x[-1] - x[-2], rtol=1e-4, atol=1e-9)
    np.testing.assert_allclose(state.poses.numpy(), u[-1], atol=1e-7)
    assert torch.equal(state.history, torch.as_tensor(x, dtype=dtype)) and torch.equal(state.pose_history, torch.as_tensor(u, dtype=dtype))
    control = pose_math.make_pose([0.02, 0.0, 0.0])[None]
    with torch.no_grad():
        nxt = sim.step(state, control)
        after = sim.step(nxt, control)
    coast = 2 * x[-1] - x[-2]  # zero acceleration: the last velocity kept
    np.testing.assert_allclose(nxt.positions.numpy(), coast, rtol=1e-5)
    np.testing.assert_allclose(nxt.velocities.numpy(), coast - x[-1], rtol=1e-3, atol=1e-8)
    np.testing.assert_allclose(nxt.poses.numpy(), control, atol=1e-7)
    assert nxt.frame == 1 and nxt.history.shape == (HISTORY + 1, 4, 3) and nxt.pose_history.shape == (HISTORY, 1, 7)
    np.testing.assert_allclose(nxt.history[:-1].numpy(), x[1:], rtol=1e-6)
    np.testing.assert_allclose(nxt.pose_history[-1].numpy(), control, atol=1e-7)
    np.testing.assert_allclose(nxt.pose_history[:-1].numpy(), u[1:], atol=1e-7)
    assert after.frame == 2
    with pytest.raises(ValueError, match=r"controls must have shape \(1, 7\), got \(2, 7\)"):
        sim.step(state, np.concatenate([control, control]))


def test_settings_choose_the_graph():
    meshes = SceneMeshes.from_arrays(_wall(), [True], dtype=torch.float64)
    x = torch.tensor(_history()) + torch.tensor([-0.065, 0.0, 0.0])  # within reach of the wall
    u = torch.tensor(_poses(frames=HISTORY + 1))
    ours = make_graph(S, x, u, meshes)
    assert ours.nodes["mesh"].shape[0] == 8 and ours.edges["om"][0].numel() == 8
    ablated = make_graph(GraphSettings(0.009, 0.0144, mesh_nodes=False), x, u, meshes)
    assert ablated.nodes["mesh"].shape[0] == 0
    full = GraphSettings(0.009, 0.0144, surface_velocity=True, signed_walls=True, contact_growth=True, density_rest=10.0,
                         gravity=(0.0, 0.0, -0.001), invariant=True)
    g = make_graph(full, x, u, meshes)
    ref = build_graph(x, u, meshes, 0.009, 0.0144, True, True, True, True, torch.tensor([0.0, 0.0, -0.001], dtype=torch.float64),
                      10.0, True)
    for k in ref.nodes:
        torch.testing.assert_close(g.nodes[k], ref.nodes[k])
    for k in ref.edges:
        for a, b in zip(g.edges[k], ref.edges[k]):
            torch.testing.assert_close(a, b)
    assert g.edges["ol"][2].shape[1] == 12 and g.nodes["liquid"].shape[1] == 3 * (HISTORY - 1) + 1
    surface = make_graph(GraphSettings(0.009, 0.0144, surface_velocity=True), x, u, meshes)
    assert surface.edges["ol"][2].shape[1] == 11 and surface.nodes["liquid"].shape[1] == 3 * HISTORY
    from fluidmanip.graph.baseline import build_baseline_graph

    base = GraphSettings(0.009, 0.012, kind="baseline", mesh_edges=True)
    b, ref = make_graph(base, x, u, meshes), build_baseline_graph(x, u, meshes, 0.009, 0.012, True)
    assert set(b.edges) == set(ref.edges) and "mm" in b.edges and b.ends == ref.ends
    for k in ref.edges:
        for p, q in zip(b.edges[k], ref.edges[k]):
            torch.testing.assert_close(p, q)
    assert set(make_graph(GraphSettings(0.009, 0.012, kind="baseline"), x, u, meshes).edges) == set(ref.edges) - {"mm"}


def test_gravity_is_given_in_the_settings_and_added_to_the_prediction():
    assert gravity_tensor(S, torch.zeros(1)) is None
    g = gravity_tensor(GraphSettings(0.009, 0.0144, gravity=(0.0, 0.0, -0.002)), torch.zeros(1, dtype=torch.float64))
    assert g.dtype == torch.float64 and g.tolist() == [0.0, 0.0, -0.002]
    settings = GraphSettings(0.009, 0.0144, gravity=(0.0, 0.0, -0.002))
    model = Coast(torch.float64)
    meshes = SceneMeshes.from_arrays(_wall(), [True], dtype=torch.float64)
    x = torch.tensor(_history())
    u = torch.tensor(_poses())
    hist, poses = advance(model, settings, meshes, x, u, u[-1])
    torch.testing.assert_close(hist[-1], 2 * x[-1] - x[-2] + torch.tensor([0.0, 0.0, -0.002], dtype=torch.float64))
    assert torch.equal(hist[:-1], x[1:]) and torch.equal(poses[:-1], u[1:]) and torch.equal(poses[-1], u[-1])


def test_crossing_offset_turns_the_projection_on():
    """A wall approaching at 5 mm per frame sweeps 5 cm in one step across a particle coasting along it (1 mm per
    frame in y): with an offset the step puts it back in front of the wall's face, keeping its tangential motion
    (crossing_slip, the default) or stopping where its path relative to the wall met the face; with none it
    tunnels. The path runs from the particle's last position, relative to the wall's last pose."""
    meshes = SceneMeshes.from_arrays(_wall(), [True], dtype=torch.float64)
    x = torch.tensor([[[0.01, 0.001 * t, 0.0]] for t in range(HISTORY + 1)], dtype=torch.float64)
    u = torch.tensor(np.stack([pose_math.make_pose([-0.01 - 0.005 * (HISTORY - 1 - k), 0, 0])[None] for k in range(HISTORY)]))
    control = torch.tensor(pose_math.make_pose([0.04, 0, 0])[None])
    model = Coast(torch.float64).requires_grad_(False)
    free, _ = advance(model, S, meshes, x, u, control)
    np.testing.assert_allclose(free[-1, 0].numpy(), [0.01, 0.006, 0.0], atol=1e-12)
    slip, _ = advance(model, GraphSettings(0.009, 0.0144, crossing_offset=0.003), meshes, x, u, control)
    np.testing.assert_allclose(slip[-1, 0].numpy(), [0.04 + 0.002 + 0.003, 0.006, 0.0], atol=1e-9)
    stop, _ = advance(model, GraphSettings(0.009, 0.0144, crossing_offset=0.003, crossing_slip=False), meshes, x, u, control)
    t = (0.02 - 0.002) / (0.02 + 0.03)  # body frame: from x = 0.02 (wall at -0.01) to x = -0.03 (wall at 0.04)
    np.testing.assert_allclose(stop[-1, 0].numpy(), [0.04 + 0.002 + 0.003, 0.005 + t * 0.001, 0.0], atol=1e-9)


def test_prepare_meshes_oversamples_only_for_baselines_that_ask():
    meshes = SceneMeshes.from_arrays(_wall(), [True])
    assert prepare_meshes(S, meshes) is meshes
    for factor in (1.5, 3.0):
        more = prepare_meshes(GraphSettings(0.009, 0.0144, kind="baseline", oversample=factor), meshes)
        assert len(more.vertices[0]) > len(meshes.vertices[0]), factor


def test_init_makes_up_a_history_moving_at_the_scenes_velocities():
    from fluidmanip.scenes.scene import Scene

    x = np.array([[0.0, 0.0, 0.5], [0.1, 0.0, 0.5]], np.float32)
    v = np.array([[1.0, 0.0, -0.5], [0.0, 0.3, 0.0]], np.float32)
    poses = np.zeros((3, 0, 7))
    sim = LearnedSimulator(Coast(torch.float64), S)
    moving = sim.init(Scene("moving", (), poses, x, settle_frames=0, velocities=v))
    back = np.arange(HISTORY, -1, -1)[:, None, None]
    expected = x.astype(np.float64)[None] - back * (v.astype(np.float64) * (1 / 60.0))[None]
    np.testing.assert_allclose(moving.history.numpy(), expected, rtol=1e-14, atol=1e-15)  # computed in float64
    resting = sim.init(Scene("resting", (), poses, x, settle_frames=0))
    np.testing.assert_array_equal(resting.history.numpy(), np.broadcast_to(x, (HISTORY + 1, 2, 3)))
    assert resting.frame == 0 and resting.pose_history.shape == (HISTORY, 0, 7)


def test_init_and_set_meshes_hand_over_the_objects():
    """The scene's objects reach the simulator's meshes with their kinematic and floor flags; the state starts at the
    poses of frame 0."""
    from fluidmanip.scenes.scene import ObjectType, Scene, SceneObject

    box = trimesh.creation.box([0.1, 0.1, 0.1])
    floor = trimesh.creation.box([0.5, 0.5, 0.02])
    objs = (SceneObject("floor", "floor", np.asarray(floor.vertices, np.float32), np.asarray(floor.faces, np.int32),
                        ObjectType.STATIONARY, True),
            SceneObject("box", "box", np.asarray(box.vertices, np.float32), np.asarray(box.faces, np.int32),
                        ObjectType.KINEMATIC, False))
    poses = np.stack([np.stack([pose_math.IDENTITY, pose_math.make_pose([0.01 * t, 0, 0.2])]) for t in range(3)])
    sim = LearnedSimulator(Coast(torch.float64), S)
    state = sim.init(Scene("two", objs, poses, np.array([[0.3, 0.0, 0.1]], np.float32), settle_frames=0))
    assert sim.meshes.kinematic.tolist() == [False, True] and sim.meshes.planes.tolist() == [True, False]
    assert [len(v) for v in sim.meshes.vertices] == [8, 8]
    np.testing.assert_array_equal(state.poses.numpy(), poses[0])
    np.testing.assert_array_equal(state.pose_history.numpy(), np.broadcast_to(poses[0], (HISTORY, 2, 7)))
    sim.set_meshes([(box.vertices, box.faces)], [False], planes=[True])
    assert sim.meshes.planes.tolist() == [True] and sim.meshes.kinematic.tolist() == [False]
    assert sim.meshes.vertices[0].dtype == torch.float64


def test_from_checkpoint_reads_the_settings_and_takes_overrides():
    from pathlib import Path

    from fluidmanip.checkpoint import simulator_from_checkpoint

    path = Path(__file__).resolve().parents[1] / "fluidmanip" / "assets" / "demo_model.pt"
    ref, _ = simulator_from_checkpoint(path)
    sim = LearnedSimulator.from_checkpoint(path)
    assert sim.settings == ref.settings and sim.device == torch.device("cpu")
    raw = LearnedSimulator.from_checkpoint(str(path), device="cpu", crossing_offset=0.0)
    assert raw.settings.crossing_offset == 0.0 and raw.settings.r_liquid == ref.settings.r_liquid
    for a, b in zip(sim.model.state_dict().values(), ref.model.state_dict().values()):
        assert torch.equal(a, b)


def test_settings_hand_floor_catch_and_acceleration_lags_to_the_graph():
    """A particle 5 cm below a floor's top face (past its contact band) gets a floor edge only with ``floor_catch``,
    and ``acceleration_lags`` keeps only the newest accelerations: both settings reach ``build_graph``."""
    slab = trimesh.creation.box([1.0, 1.0, 0.02])
    slab.apply_translation([0.0, 0.0, -0.01])  # top face at z = 0
    meshes = SceneMeshes.from_arrays([(slab.vertices, slab.faces)], [False], dtype=torch.float64, planes=[True])
    x = torch.tensor(_history()) - torch.tensor([0.0, 0.0, 0.115])  # z from -0.065 to -0.035: below the top face
    u = torch.tensor(np.repeat(pose_math.make_pose([0.0, 0.0, 0.0])[None, None], HISTORY + 1, 0))
    base = dict(invariant=True, gravity=(0.0, 0.0, -0.001), signed_walls=True)
    g = make_graph(GraphSettings(0.009, 0.0144, floor_catch=True, acceleration_lags=1, **base), x, u, meshes)
    ref = build_graph(x, u, meshes, 0.009, 0.0144, True, False, True, False, torch.tensor([0.0, 0.0, -0.001], dtype=torch.float64),
                      None, True, True, 1)
    for k in ref.nodes:
        torch.testing.assert_close(g.nodes[k], ref.nodes[k])
    for k in ref.edges:
        for a, b in zip(g.edges[k], ref.edges[k]):
            torch.testing.assert_close(a, b)
    assert sorted(g.edges["ol"][0].tolist()) == [0, 1, 2, 3]  # every particle is caught by the floor
    plain = make_graph(GraphSettings(0.009, 0.0144, **base), x, u, meshes)
    assert plain.edges["ol"][0].numel() == 0  # without floor_catch the deep particles see no wall
    assert plain.nodes["liquid"].shape[1] == 3 * (HISTORY - 1) and g.nodes["liquid"].shape[1] == 3
    torch.testing.assert_close(g.nodes["liquid"], plain.nodes["liquid"][:, :3])  # the newest acceleration
