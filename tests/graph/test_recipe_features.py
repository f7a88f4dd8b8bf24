"""The learned-physics graph options: Galilean-invariant features, the contact band that grows with
speed, and gravity given to the integrator."""

import numpy as np
import torch
import trimesh

from fluidmanip.geometry import pose
from fluidmanip.graph.build import SceneMeshes, build_graph
from fluidmanip.simulator import GraphSettings, advance

from test_build import S, feats, scene


def boosted(x, u, vel):
    """The same scene seen from a frame moving at ``vel`` (m / frame) the other way: every particle and
    object gets the displacement ``vel * t`` at frame t."""
    t_x = torch.arange(x.shape[0], dtype=x.dtype)[:, None, None]
    t_u = torch.arange(1, u.shape[0] + 1, dtype=x.dtype)[:, None, None]  # poses run one frame ahead of positions
    u2 = u.clone()
    u2[..., :3] += vel * t_u
    return x + vel * t_x, u2


def test_invariant_features_do_not_see_a_uniform_velocity(rng):
    x, u, meshes = scene(rng)
    vel = torch.tensor([0.004, -0.002, 0.011], dtype=x.dtype)
    x2, u2 = boosted(x, u, vel)
    a = feats(build_graph(x, u, meshes, 1.5 * S, 2.4 * S, invariant=True))
    b = feats(build_graph(x2, u2, meshes, 1.5 * S, 2.4 * S, invariant=True))
    for k in ("liquid", "ll", "ll_idx", "ol", "ol_idx"):
        torch.testing.assert_close(a[k], b[k], atol=1e-9, rtol=0)
    assert a["liquid"].shape[1] == 12 and a["ll"].shape[1] == 7 and a["ol"].shape[1] == 11
    # The paper's features do see it: absolute velocities are node features.
    p = feats(build_graph(x, u, meshes, 1.5 * S, 2.4 * S))
    q = feats(build_graph(x2, u2, meshes, 1.5 * S, 2.4 * S))
    assert not torch.allclose(p["liquid"], q["liquid"])


def test_invariant_features_hold_accelerations_and_relative_velocities():
    """Two particles by hand: node features are second differences minus gravity, newest first; the ll
    edge carries the sender's last displacement minus the receiver's."""
    meshes = SceneMeshes.from_arrays([], [], dtype=torch.float64)
    t = torch.arange(6, dtype=torch.float64)[:, None]
    p0 = torch.cat([0.001 * t, 0 * t, -0.0005 * t * t], -1)  # constant acceleration [0, 0, -0.001]
    p1 = torch.cat([0.004 + 0.002 * t, 0 * t, 0 * t], -1)  # uniform motion
    x = torch.stack([p0, p1], 1)
    g = torch.tensor([0.0, 0.0, -0.0027], dtype=torch.float64)
    graph = build_graph(x, torch.zeros((6, 0, 7), dtype=torch.float64), meshes, 0.03, 0.01, invariant=True, gravity=g)
    torch.testing.assert_close(graph.nodes["liquid"][0], torch.tensor([0, 0, -0.001 + 0.0027] * 4, dtype=torch.float64))
    torch.testing.assert_close(graph.nodes["liquid"][1], torch.tensor([0, 0, 0.0027] * 4, dtype=torch.float64))
    r, s, f = graph.edges["ll"]
    k = int(torch.nonzero((r == 0) & (s == 1))[0])
    rel = x[-1, 1] - x[-1, 0]
    torch.testing.assert_close(f[k, :3], rel)
    torch.testing.assert_close(f[k, 4:], (x[5, 1] - x[4, 1]) - (x[5, 0] - x[4, 0]))


def test_contact_band_grows_with_displacement():
    """A particle 30 mm above a floor falling 40 mm per frame: outside the 14 mm band, but within it
    once the band grows by its displacement; a resting particle at the same height gets no edge."""
    floor = trimesh.creation.box([0.5, 0.5, 0.02])
    floor.apply_translation([0, 0, -0.01])
    meshes = SceneMeshes.from_arrays([(floor.vertices, floor.faces)], [False], dtype=torch.float64)
    z = torch.tensor([0.03 + 0.04 * (5 - t) for t in range(6)], dtype=torch.float64)
    falling = torch.stack([torch.zeros(6, dtype=torch.float64), torch.zeros(6, dtype=torch.float64), z], -1)
    resting = torch.tensor([0.1, 0.0, 0.03], dtype=torch.float64).expand(6, 3)
    x = torch.stack([falling, resting], 1)
    u = torch.tensor(np.broadcast_to(pose.make_pose([0, 0, 0]), (6, 1, 7)).copy())
    plain = build_graph(x, u, meshes, 1.5 * S, 2.4 * S)
    grown = build_graph(x, u, meshes, 1.5 * S, 2.4 * S, contact_growth=True)
    assert plain.edges["ol"][0].numel() == 0
    assert grown.edges["ol"][0].tolist() == [0]
    torch.testing.assert_close(grown.edges["ol"][2][0, :3], torch.tensor([0.0, 0.0, -0.03], dtype=torch.float64))


class _Zero(torch.nn.Module):
    """A network that predicts a normalized zero; its target statistics are the identity."""

    def __init__(self):
        super().__init__()
        from fluidmanip.models.mlp import Normalizer

        self.target = Normalizer(3)
        self.w = torch.nn.Parameter(torch.zeros(()))

    def forward(self, g):
        return torch.zeros((g.num_liquid, 3), dtype=torch.float64) * self.w


def test_given_gravity_is_added_by_the_integrator():
    meshes = SceneMeshes.from_arrays([], [], dtype=torch.float64)
    x = torch.zeros((6, 3, 3), dtype=torch.float64) + torch.arange(3, dtype=torch.float64)[None, :, None]
    g = (0.0, 0.0, -9.81 / 3600.0)
    base = dict(r_liquid=0.01, r_object=0.01, mesh_nodes=False)
    model = _Zero().double()
    learned, _ = advance(model, GraphSettings(**base), meshes, x, torch.zeros((5, 0, 7)), torch.zeros((0, 7)))
    given, _ = advance(model, GraphSettings(**base, gravity=g), meshes, x, torch.zeros((5, 0, 7)), torch.zeros((0, 7)))
    torch.testing.assert_close(learned[-1], x[-1])
    torch.testing.assert_close(given[-1], x[-1] + torch.tensor(g, dtype=torch.float64))


def test_density_feature_is_zero_at_rest_and_grows_under_compression():
    from fluidmanip.graph.build import lattice_density

    rest = lattice_density(1.8)
    g = np.arange(9) * S
    lat = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    x = torch.tensor(np.broadcast_to(lat, (6,) + lat.shape).copy())
    meshes = SceneMeshes.from_arrays([], [], dtype=torch.float64)
    none = torch.zeros((6, 0, 7), dtype=torch.float64)
    centre = int(np.argmin(np.linalg.norm(lat - lat.mean(0), axis=1)))
    d = build_graph(x, none, meshes, 1.8 * S, 2.4 * S, density_rest=rest).nodes["liquid"]
    assert d.shape[1] == 16
    assert abs(float(d[centre, -1])) < 1e-9
    squeezed = build_graph(0.97 * x, none, meshes, 1.8 * S, 2.4 * S, density_rest=rest).nodes["liquid"]
    assert float(squeezed[centre, -1]) > 0.05
    # Differentiable in the positions (control needs it).
    xr = x.clone().requires_grad_(True)
    build_graph(xr, none, meshes, 1.8 * S, 2.4 * S, density_rest=rest).nodes["liquid"][:, -1].sum().backward()
    assert torch.isfinite(xr.grad).all() and xr.grad.abs().sum() > 0


def test_signed_walls_tell_inside_from_outside():
    """Two particles 2 mm from the top face of a box, one above it and one below it (inside the solid): the
    unsigned features mirror each other, the signed distance is +2 mm and -2 mm."""
    box = trimesh.creation.box([0.2, 0.2, 0.02])  # top face at z = 0.01
    meshes = SceneMeshes.from_arrays([(box.vertices, box.faces)], [False], dtype=torch.float64)
    x = torch.tensor([[0.0, 0.0, 0.012], [0.05, 0.0, 0.008]], dtype=torch.float64).expand(6, 2, 3).clone()
    u = torch.tensor(np.broadcast_to(pose.make_pose([0, 0, 0]), (6, 1, 7)).copy())
    plain = build_graph(x, u, meshes, 1.5 * S, 2.4 * S)
    signed = build_graph(x, u, meshes, 1.5 * S, 2.4 * S, signed_walls=True)
    r, _, f = signed.edges["ol"]
    assert f.shape[1] == plain.edges["ol"][2].shape[1] + 1
    by_particle = {int(i): row for i, row in zip(r, f)}
    torch.testing.assert_close(by_particle[0][-1], torch.tensor(0.002, dtype=torch.float64))
    torch.testing.assert_close(by_particle[1][-1], torch.tensor(-0.002, dtype=torch.float64))
    torch.testing.assert_close(by_particle[0][2], -by_particle[1][2])  # c - p points down, then up
    # The magnitude is differentiable in the particle's position (the sign is a discrete choice).
    xg = x.clone().requires_grad_(True)
    d = build_graph(xg, u, meshes, 1.5 * S, 2.4 * S, signed_walls=True).edges["ol"][2][:, -1].sum()
    (grad,) = torch.autograd.grad(d, xg)
    torch.testing.assert_close(grad[-1, :, 2], torch.tensor([1.0, 1.0], dtype=torch.float64))


def test_acceleration_lags_keep_the_newest_accelerations(rng):
    """``acceleration_lags`` k keeps the first 3 k liquid columns (newest first) and changes nothing else."""
    x, u, meshes = scene(rng)
    full = feats(build_graph(x, u, meshes, 1.5 * S, 2.4 * S, invariant=True))
    for k in (0, 1, 4):
        part = feats(build_graph(x, u, meshes, 1.5 * S, 2.4 * S, invariant=True, acceleration_lags=k))
        assert part["liquid"].shape[1] == 3 * k
        torch.testing.assert_close(part["liquid"], full["liquid"][:, :3 * k], atol=0, rtol=0)
        for key in ("ll", "ll_idx", "ol", "ol_idx"):
            torch.testing.assert_close(part[key], full[key], atol=0, rtol=0)
    # Newest first: the kept lag is x_t - 2 x_{t-1} + x_{t-2}.
    one = build_graph(x, u, meshes, 1.5 * S, 2.4 * S, invariant=True, acceleration_lags=1).nodes["liquid"]
    torch.testing.assert_close(one, x[-1] - 2 * x[-2] + x[-3])


def test_without_acceleration_lags_a_lone_drop_forgets_its_past():
    """A particle with no neighbour and no wall nearby: at 0 lags its prediction is the same whatever its past
    accelerations were, so a spurious acceleration cannot feed on itself; with all lags it is not."""
    from fluidmanip.models.registry import build_model

    meshes = SceneMeshes.from_arrays([], [], dtype=torch.float64)
    t = torch.arange(6, dtype=torch.float64)[:, None]
    calm = torch.cat([0.001 * t, 0 * t, 0 * t], -1)[:, None]  # [6, 1, 3]
    kicked = calm.clone()
    kicked[-1, 0, 2] += 0.004  # a 4 mm/frame^2 kick in its last step
    u = torch.zeros((6, 0, 7), dtype=torch.float64)
    g = torch.tensor([0.0, 0.0, -0.0027], dtype=torch.float64)
    for lags, same in ((0, True), (None, False)):
        settings = GraphSettings(r_liquid=0.01, r_object=0.01, invariant=True, surface_velocity=True, gravity=tuple(g.tolist()),
                                 acceleration_lags=lags)
        dim = 12 if lags is None else 3 * lags
        torch.manual_seed(0)
        model = build_model("full", latent=8, steps=1, layers=1, liquid_dim=dim, ll_dim=7, ol_dim=11).double()
        a, _ = advance(model, settings, meshes, calm, u[1:], u[0])
        b, _ = advance(model, settings, meshes, kicked, u[1:], u[0])
        # The predicted accelerations: the newest second differences of the advanced histories.
        da = (a[-1] - 2 * a[-2] + a[-3]) - (b[-1] - 2 * b[-2] + b[-3])
        assert bool(torch.all(da.abs() < 1e-15)) == same


def test_an_empty_liquid_object_edge_set_has_the_width_of_a_full_one(rng):
    """Liquid far from every wall (a splash in flight) gets ``ol`` features ``[0, F]`` with the F that edges have
    near a wall, for every mix of the options that add columns, so a batch may mix both."""
    import itertools

    x, u, meshes = scene(rng)
    far = x + torch.tensor([0.0, 0.0, 5.0], dtype=x.dtype)
    for invariant, surface, signed in itertools.product((False, True), repeat=3):
        kw = dict(invariant=invariant, surface_velocity=surface, signed_walls=signed)
        near = build_graph(x, u, meshes, 1.5 * S, 2.4 * S, **kw).edges["ol"][2]
        away = build_graph(far, u, meshes, 1.5 * S, 2.4 * S, **kw).edges["ol"][2]
        assert near.shape[0] > 0 and away.shape[0] == 0
        assert away.shape[1] == near.shape[1] == 8 + 3 * (invariant or surface) + signed, kw
