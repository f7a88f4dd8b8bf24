"""The support memory: a particle's last a - g split into pair pushes that cancel and wall pushes that turn with
their walls."""

import numpy as np
import pytest
import torch
import trimesh

from fluidmanip.geometry import pose
from fluidmanip.graph.build import SceneMeshes, build_graph, lattice_density
from fluidmanip.graph.memory import decompose, pair_weight, support_memory
from fluidmanip.graph.neighbors import radius_pairs

S = 0.006
G = torch.tensor([0.0, 0.0, -9.81 / 3600], dtype=torch.float64)


def _unit(v):
    return v / torch.linalg.norm(v, dim=-1, keepdim=True)


def _layer(n=4):
    """An n x n layer of particles one spacing apart, half a spacing above z = 0."""
    g = np.arange(n) * S
    xy = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2) - g.mean()
    return torch.tensor(np.c_[xy, np.full(len(xy), 0.5 * S)])


def test_decompose_explains_pushes_in_its_range_and_the_pairs_cancel(rng):
    x = torch.tensor(rng.uniform(0, 4 * S, (40, 3)))
    recv, send = radius_pairs(x, 1.6 * S)
    d = _unit(x[send] - x[recv])
    wall_recv = torch.nonzero(x[:, 2] < 1.2 * S).squeeze(1)
    wall_dir = _unit(torch.tensor(rng.normal(size=(wall_recv.numel(), 3))) + torch.tensor([0.0, 0.0, 3.0]))
    pair0 = torch.tensor(rng.normal(size=recv.numel()))
    wall0 = torch.tensor(rng.normal(size=wall_recv.numel()))
    f = pair0[:, None] * d
    b = torch.zeros_like(x).index_add(0, recv, f).index_add(0, send, -f).index_add(0, wall_recv, wall0[:, None] * wall_dir)
    pair, wall = decompose(b, d, recv, send, wall_dir, wall_recv, ridge=1e-8, iterations=400)
    f = pair[:, None] * d
    pairs = torch.zeros_like(x).index_add(0, recv, f).index_add(0, send, -f)
    walls = torch.zeros_like(x).index_add(0, wall_recv, wall[:, None] * wall_dir)
    assert float(torch.linalg.norm(pairs + walls - b) / torch.linalg.norm(b)) < 1e-4
    torch.testing.assert_close(pairs.sum(0), torch.zeros(3, dtype=x.dtype), atol=1e-12, rtol=0)  # equal and opposite
    # the smallest such pushes: no longer than the ones that made b
    assert float((pair**2).sum() + (wall**2).sum()) <= float((pair0**2).sum() + (wall0**2).sum()) + 1e-9
    zero = decompose(torch.zeros_like(x), d, recv, send, wall_dir, wall_recv)
    assert all(float(z.abs().max()) == 0.0 for z in zero)  # free fall: nothing to remember


@pytest.mark.parametrize("pairs", [True, False])
def test_assembled_blocks_give_the_pushes_of_the_differentiable_path(rng, pairs):
    """Without gradients the normal matrix is assembled as 3 x 3 blocks: the same pushes as the edge-by-edge path
    that gradients take, with a particle that has no pair, one with no wall, and no pairs at all. (A ridge that
    conditions the system well: at the default ridge, 60 steps of conjugate gradients carry rounding differences
    of either order of summation up to a per cent, in float32 and float64 alike.)"""
    x = torch.tensor(rng.uniform(0, 4 * S, (40, 3)))
    x[0] = torch.tensor([1.0, 1.0, 0.5 * S], dtype=torch.float64)  # far from the others: walls only
    recv, send = radius_pairs(x, 1.6 * S) if pairs else (torch.zeros(0, dtype=torch.int64),) * 2
    d = _unit(x[send] - x[recv]) * torch.tensor(rng.uniform(0.2, 1.0, (recv.numel(), 1)))  # smoothed columns
    wall_recv = torch.nonzero(x[:, 2] < 1.2 * S).squeeze(1)
    wall_dir = _unit(torch.tensor(rng.normal(size=(wall_recv.numel(), 3))) + torch.tensor([0.0, 0.0, 3.0]))
    b = torch.tensor(rng.normal(size=(40, 3)))
    with torch.no_grad():
        fast = decompose(b, d, recv, send, wall_dir, wall_recv, ridge=0.5)
    slow = decompose(b.requires_grad_(), d, recv, send, wall_dir, wall_recv, ridge=0.5)
    assert slow[0].requires_grad and not fast[0].requires_grad
    for f, s in zip(fast, slow):
        torch.testing.assert_close(f, s.detach(), atol=1e-9, rtol=1e-9)


def test_a_resting_particle_s_support_turns_with_its_wall():
    """One particle held by one wall whose normal turns by 0.2 rad over the frame: its memory is its whole last
    support along the turned normal, shrunk only by the ridge."""
    lag = -G[None]
    n_prev = torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64)
    n_now = torch.tensor([[0.0, np.sin(0.2), np.cos(0.2)]], dtype=torch.float64)
    empty = torch.zeros(0, dtype=torch.int64)
    mem = support_memory(torch.zeros((1, 3), dtype=torch.float64), lag, empty, empty, n_now, n_prev,
                         torch.zeros(1, dtype=torch.int64), ridge=1e-3)
    torch.testing.assert_close(mem[:, :3], torch.zeros((1, 3), dtype=torch.float64))
    torch.testing.assert_close(mem[:, 3:], float(torch.linalg.norm(G)) * n_now / (1 + 1e-3), rtol=1e-9, atol=1e-12)
    # no wall, nothing to carry: a lone particle's support is not remembered
    alone = support_memory(torch.zeros((1, 3), dtype=torch.float64), lag, empty, empty, n_now[:0], n_prev[:0], empty)
    assert float(alone.abs().max()) == 0.0


def test_a_long_lag_is_clipped():
    lag = -10 * G[None]
    n = torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64)
    empty = torch.zeros(0, dtype=torch.int64)
    mem = support_memory(torch.zeros((1, 3), dtype=torch.float64), lag, empty, empty, n, n,
                         torch.zeros(1, dtype=torch.int64), clip=1.5 * float(torch.linalg.norm(G)), ridge=1e-9)
    torch.testing.assert_close(mem[0, 3:], -1.5 * G, rtol=1e-6, atol=0)


def _floor_scene(tilt):
    """A resting layer on a floor (a box whose top face is z = 0) that turns by ``tilt`` (rad) about x in the last
    frame of the history (poses at t-1 level, at t and t+1 tilted)."""
    box = trimesh.creation.box([0.2, 0.2, 0.02])
    meshes = SceneMeshes.from_arrays([(box.vertices - [0, 0, 0.01], box.faces)], [True], dtype=torch.float64)
    x = _layer()[None].repeat(6, 1, 1)  # at rest: every a - g is -g
    poses = np.zeros((6, 1, 7))
    for t in range(6):
        poses[t, 0] = pose.make_pose([0, 0, 0.0], pose.quat_from_axis_angle([1, 0, 0], tilt if t >= 4 else 0.0))
    return x, torch.tensor(poses), meshes


def _build(x, poses, meshes, **kw):
    return build_graph(x, poses, meshes, 1.5 * S, 2.4 * S, invariant=True, gravity=G, signed_walls=True, **kw)


@pytest.mark.parametrize("tilt", [0.0, 0.05])
def test_a_resting_layer_s_weight_is_remembered_by_the_floor_and_turns_with_it(tilt):
    x, poses, meshes = _floor_scene(tilt)
    g = _build(x, poses, meshes, support_memory=True)
    mem = g.nodes["liquid"][:, 12:18]
    weight = x.shape[1] * float(torch.linalg.norm(G))
    torch.testing.assert_close(mem[:, :3].sum(0), torch.zeros(3, dtype=x.dtype), atol=1e-12, rtol=0)  # pairs cancel
    total = mem[:, 3:].sum(0)
    up = torch.tensor([0.0, -np.sin(tilt), np.cos(tilt)])  # the floor's normal at t
    assert abs(float(torch.linalg.norm(total)) / weight - 1) < 0.02
    assert float(_unit(total) @ up) > np.cos(0.005)
    # with the floor still, the memory gives each particle its last support back
    if tilt == 0.0:
        torch.testing.assert_close(mem[:, :3] + mem[:, 3:], -G.expand(x.shape[1], 3), rtol=0.02, atol=1e-7)


def test_memory_columns_follow_the_accelerations_and_leave_the_rest_in_place():
    x, poses, meshes = _floor_scene(0.05)
    kw = dict(density_rest=lattice_density(1.5), head_radius=1.5 * S, acceleration_lags=4)
    plain, mem = _build(x, poses, meshes, **kw).nodes["liquid"], _build(x, poses, meshes, support_memory=True, **kw).nodes["liquid"]
    assert plain.shape[1] == 14 and mem.shape[1] == 20
    torch.testing.assert_close(mem[:, :12], plain[:, :12])
    torch.testing.assert_close(mem[:, 18:], plain[:, 12:])  # density, then the head last
    with pytest.raises(ValueError, match="support_memory splits the newest a - g"):
        build_graph(x, poses, meshes, 1.5 * S, 2.4 * S, support_memory=True)


def test_memory_lags_read_the_mean_of_the_newest_accelerations():
    """A particle just above a still floor whose last four accelerations are 0.1, 0.2, 0.3 and 0.4 mm / frame^2 up
    (oldest first): one lag remembers the newest a - g, four remember their mean; a 5th lag does not exist."""
    box = trimesh.creation.box([0.2, 0.2, 0.02])
    meshes = SceneMeshes.from_arrays([(box.vertices - [0, 0, 0.01], box.faces)], [True], dtype=torch.float64)
    up = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    z = 0.5 * S + 1e-4 * torch.tensor([0.0, 0.0, 1.0, 4.0, 10.0, 20.0], dtype=torch.float64)  # second differences 1..4
    x = (up * z[:, None])[:, None, :]  # [6, 1, 3]
    poses = torch.zeros((6, 1, 7), dtype=torch.float64)
    poses[..., 6] = 1.0
    lags = 1e-4 * torch.tensor([1.0, 2.0, 3.0, 4.0], dtype=torch.float64) - G[2]
    for k, want in ((1, lags[-1]), (4, lags.mean())):
        g = _build(x, poses, meshes, support_memory=True, memory_lags=k)
        torch.testing.assert_close(g.nodes["liquid"][0, 15:18], want * up / (1 + 0.005), rtol=1e-6, atol=1e-12)
    with pytest.raises(ValueError, match="memory_lags must lie in 1 .. 4"):
        _build(x, poses, meshes, support_memory=True, memory_lags=5)


def _hanging_pair(r):
    """Particle 0 on a floor (wall normal up), particle 1 at distance ``r`` beside it, level, both with a - g = +g:
    only the pair can explain particle 1's support. Returns the memory ``[2, 6]`` without and with smoothing."""
    radius = 1.5 * S
    x = torch.tensor([[0.0, 0.0, 0.5 * S], [r, 0.0, 0.5 * S + 0.3 * S]], dtype=torch.float64)
    recv, send = radius_pairs(x, radius)
    n = torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64)
    lag = -G.expand(2, 3)
    wall_recv = torch.zeros(1, dtype=torch.int64)
    plain = support_memory(x, lag, recv, send, n, n, wall_recv, ridge=1e-6, iterations=200)
    smooth = support_memory(x, lag, recv, send, n, n, wall_recv, ridge=1e-6, iterations=200, x_now=x, smooth_radius=radius)
    return plain, smooth


def test_smoothed_memory_does_not_jump_when_a_pair_leaves_the_radius():
    """Plain, the memory of the particle beside the floor particle jumps by a good share of g as their distance
    crosses the radius; weighted by the pair's kernel, it fades to nothing before the pair leaves."""
    radius = 1.5 * S
    # the pair's length is sqrt(d^2 + (0.3 S)^2); pick d so it sits just inside and just outside the radius
    inside = float(np.sqrt((radius * (1 - 1e-4)) ** 2 - (0.3 * S) ** 2))
    outside = float(np.sqrt((radius * (1 + 1e-4)) ** 2 - (0.3 * S) ** 2))
    p_in, s_in = _hanging_pair(inside)
    p_out, s_out = _hanging_pair(outside)
    g = float(torch.linalg.norm(G))
    assert float(torch.linalg.norm(p_in[1] - p_out[1])) > 0.05 * g  # plain: a jump at the radius
    assert float(torch.linalg.norm(s_in[1] - s_out[1])) < 1e-4 * g  # smoothed: continuous (the plain jump is 500 times this)
    # well inside the radius the smoothed pair still carries the support
    _, s_near = _hanging_pair(S)
    assert float(torch.linalg.norm(s_near[1, :3])) > 0.05 * g


def test_pair_weight_is_a_kernel_of_both_frames_distances():
    radius = 1.5 * S
    x0 = torch.tensor([[0.0, 0.0, 0.0], [0.5 * radius, 0.0, 0.0], [0.0, 0.9 * radius, 0.0]], dtype=torch.float64)
    x1 = x0.clone()
    x1[2, 1] = 1.1 * radius  # the third particle has left the radius at t
    recv, send = torch.tensor([0, 1, 0]), torch.tensor([1, 0, 2])
    w = pair_weight(x0, x1, recv, send, radius)
    torch.testing.assert_close(w[:2], torch.ones(2, dtype=torch.float64))  # R / 2 at both frames: 1, both directions
    assert float(w[2]) == 0.0
    w_still = pair_weight(x0, x0, recv, send, radius)
    torch.testing.assert_close(w_still[2], torch.tensor((1 - 0.81) ** 3 / 0.421875, dtype=torch.float64))
