"""The pairwise decoder: the liquid's internal forces are equal and opposite, so a splash in flight falls at the
given gravity whatever the weights; walls still push."""

import numpy as np
import pytest
import torch
import trimesh

from fluidmanip.experiments.probes import free_fall, lone_drop
from fluidmanip.graph.build import SceneMeshes, build_graph, lattice_column, liquid_head
from fluidmanip.models.registry import build_model
from fluidmanip.simulator import GraphSettings, LearnedSimulator

S = 0.006
G = (0.0, 0.0, -9.81 / 3600)


def _model(pairwise: bool, seed: int = 0, **kw):
    torch.manual_seed(seed)
    kw = {"liquid_dim": 12, **kw}
    m = build_model("full", latent=16, steps=2, layers=2, ll_dim=7, ol_dim=12, pairwise=pairwise, **kw).double()
    # Statistics far from (0, 1), so that a shift or a scale the decoder mishandles shows.
    for norm in m.in_norm.values():
        d = norm.mean.shape[0]
        norm.set(0.001 * torch.randn(d, dtype=torch.float64), 0.002 + 0.01 * torch.rand(d, dtype=torch.float64))
    m.target.set(torch.tensor([1e-4, -2e-4, 2.7e-3]), torch.tensor([8e-4, 9e-4, 1.7e-3]))
    with torch.no_grad():  # output layers away from zero, so every term is felt
        for p in m.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return m


def _cluster(rng, n=60, walls=()):
    t = torch.arange(6, dtype=torch.float64)[:, None, None]
    base = torch.tensor(rng.uniform(-0.008, 0.008, (n, 3)))
    vel = torch.tensor(rng.normal(scale=0.0005, size=(n, 3)))
    x = base[None] + vel[None] * t + torch.tensor(rng.normal(scale=3e-4, size=(6, n, 3)))
    meshes = SceneMeshes.from_arrays([(w.vertices, w.faces) for w in walls], [False] * len(walls), dtype=torch.float64)
    poses = torch.zeros((6, len(walls), 7), dtype=torch.float64)
    poses[..., 6] = 1.0
    return x, poses, meshes


def _graph(x, poses, meshes):
    return build_graph(x, poses, meshes, 1.8 * S, 2.4 * S, invariant=True, surface_velocity=True,
                       gravity=torch.tensor(G, dtype=torch.float64), signed_walls=True)


def test_internal_forces_cancel_and_walls_push(rng):
    x, poses, meshes = _cluster(rng)
    g = _graph(x, poses, meshes)
    assert g.edges["ll"][0].numel() > 200  # a real cluster: every particle has neighbours
    pair, plain = _model(True), _model(False)
    a = pair.target.inverse(pair(g))  # [N, 3] m / frame^2, without gravity
    assert a.abs().max() > 1e-5  # the particles do push each other
    assert float(a.sum(0).abs().max().detach()) < 1e-12 * float(a.abs().sum().detach())
    assert plain.target.inverse(plain(g)).sum(0).abs().max() > 1e-4  # the node decoder has a net force
    # A wall under the cluster adds forces that no pair cancels.
    slab = trimesh.creation.box([0.2, 0.2, 0.02])
    slab.apply_translation([0, 0, -0.0235])
    xw, pw, mw = _cluster(np.random.default_rng(1), walls=(slab,))
    gw = _graph(xw, pw, mw)
    assert gw.edges["ol"][0].numel() > 0
    assert pair.target.inverse(pair(gw)).sum(0).abs().max() > 1e-5


def test_pair_forces_are_antisymmetric_edge_by_edge(rng):
    x, poses, meshes = _cluster(rng)
    g = _graph(x, poses, meshes)
    m = _model(True)
    captured = {}
    m.pair_decoder.register_forward_hook(lambda mod, inp, out: captured.update(coef=out))
    m(g)
    recv, send = g.edges["ll"][:2]
    key = {(int(r), int(s)): k for k, (r, s) in enumerate(zip(recv, send))}
    rev = torch.tensor([key[(int(s), int(r))] for r, s in zip(recv, send)])
    # The same alpha, beta for ij and ji (to rounding: rows of one matrix product may round differently).
    torch.testing.assert_close(captured["coef"], captured["coef"][rev], atol=1e-13, rtol=0)


def test_a_pairwise_network_leaves_free_fall_alone():
    """Untrained weights: a falling block keeps its centre of mass at g and a lone drop falls freely."""
    settings = GraphSettings(r_liquid=1.8 * S, r_object=2.4 * S, invariant=True, surface_velocity=True, gravity=G,
                             signed_walls=True)
    sim = LearnedSimulator(_model(True), settings)
    r = free_fall(sim, S)
    assert abs(r["acceleration_over_g"] - 1.0) < 1e-6
    drop = lone_drop(sim, S)
    assert abs(drop["excess_over_g"]) < 1e-5 and abs(drop["memory"]) < 1e-5  # float32 positions 3 m up
    other = free_fall(LearnedSimulator(_model(False), settings), S)
    assert abs(other["acceleration_over_g"] - 1.0) > 1e-3


def test_pairwise_needs_the_invariant_pair_features():
    with pytest.raises(ValueError, match="ll_dim 7"):
        build_model("full", latent=8, steps=1, layers=1, pairwise=True)
    m = build_model("full", latent=8, steps=1, layers=1, liquid_dim=12, ll_dim=7, ol_dim=12, pairwise=True, linear_skip=True)
    assert set(m.skip) == {"ol"} and not hasattr(m, "decoder")


def test_set_coefficients_give_the_documented_forces(rng):
    """With the decoders' outputs fixed (alpha, beta for every pair, w for every wall edge), each particle's output is
    ``sum_j alpha d_ij + beta u_ij + w * (its wall edges) - mean / std``: ``d_ij`` the unit vector from i to j and
    ``u_ij`` j's last displacement minus i's, in the ll normalizer's units; both re-derived here from positions."""
    slab = trimesh.creation.box([0.2, 0.2, 0.02])
    slab.apply_translation([0, 0, -0.0235])
    x, poses, meshes = _cluster(rng, n=30, walls=(slab,))
    g = _graph(x, poses, meshes)
    m = _model(True)
    alpha, beta, w = 0.3, -0.7, torch.tensor([0.1, 0.2, -0.4], dtype=torch.float64)
    m.pair_decoder.register_forward_hook(lambda mod, inp, out: torch.stack(
        [torch.full_like(out[:, 0], alpha), torch.full_like(out[:, 1], beta)], 1))
    m.wall_decoder.register_forward_hook(lambda mod, inp, out: w.expand_as(out).clone())
    got = m(g).detach()
    recv, send = g.edges["ll"][:2]
    ol_recv = g.edges["ol"][0]
    assert 0 < torch.unique(ol_recv).numel() < x.shape[1]  # some particles touch the slab, some do not
    off = x[-1, send] - x[-1, recv]
    vel = x[-1] - x[-2]
    u = (vel[send] - vel[recv]) / m.in_norm["ll"].std[4:7]
    want = torch.zeros((x.shape[1], 3), dtype=torch.float64)
    want.index_add_(0, recv, alpha * off / off.norm(dim=1, keepdim=True) + beta * u)
    want.index_add_(0, ol_recv, w.expand(ol_recv.numel(), 3))
    want = want - m.target.mean / m.target.std
    torch.testing.assert_close(got, want, atol=1e-9, rtol=1e-9)


@pytest.mark.parametrize("layers", [1, 3])
def test_pair_and_wall_decoders_have_the_processor_width_and_depth_and_no_norm(layers):
    m = build_model("full", latent=8, steps=1, layers=layers, liquid_dim=12, ll_dim=7, ol_dim=12, pairwise=True)
    for dec, d_in, d_out in ((m.pair_decoder, 9, 2), (m.wall_decoder, 8, 3)):
        lin = [mod for mod in dec.modules() if isinstance(mod, torch.nn.Linear)]
        assert [(l.in_features, l.out_features) for l in lin] == [(d_in, 8)] + [(8, 8)] * (layers - 1) + [(8, d_out)]
        assert not any(isinstance(mod, torch.nn.LayerNorm) for mod in dec.modules())


def _slab_scene(rng, tilt: float = 0.0, n: int = 30):
    """A cluster resting on a slab whose top face is tilted by ``tilt`` rad about the x axis, the liquid pushed
    into it (some particles inside the solid)."""
    slab = trimesh.creation.box([0.2, 0.2, 0.02])
    slab.apply_translation([0, 0, -0.0175])
    slab.apply_transform(trimesh.transformations.rotation_matrix(tilt, [1, 0, 0]))
    return _cluster(rng, n=n, walls=(slab,)), slab


def _normals(slab, p):
    """Unit normals from the slab to points ``p`` ``[E, 3]`` (out of the solid for points inside it)."""
    closest, _, tri = trimesh.proximity.closest_point(slab, p)
    return torch.tensor(slab.face_normals[tri])


@pytest.mark.parametrize("tilt", [0.0, 0.5])
def test_normal_walls_push_along_the_normal_and_drag_against_sliding(rng, tilt):
    """``wall_force: normal`` with the decoder's (gamma, delta_t, delta_n) fixed: each edge's force, brought back to
    m / frame^2, is gamma along the slab's face normal plus the deltas times the tangential and normal parts of the
    surface's relative displacement, all times one scale; the normal is re-derived from the mesh."""
    (x, poses, meshes), slab = _slab_scene(rng, tilt)
    g = _graph(x, poses, meshes)
    m = _model(True, wall_force="normal")
    assert "ol" not in (m.skip or {})
    recv = g.edges["ol"][0]
    assert recv.numel() > 5
    inside = g.edges["ol"][2][:, 11] < 0
    assert inside.any() and (~inside).any()  # both sides of the face are exercised
    n = _normals(slab, x[-1, recv].numpy())
    rel = g.edges["ol"][2][:, 8:11] / m.in_norm["ol"].std[8:11].mean()
    rel_n = (rel * n).sum(-1, keepdim=True) * n
    sigma = m.target.std.mean()
    for coef, want in (((1.0, 0.0, 0.0), n), ((0.0, 1.0, 0.0), rel - rel_n), ((0.0, 0.0, 1.0), rel_n)):
        c = torch.tensor(coef, dtype=torch.float64)
        m.wall_decoder._forward_hooks.clear()
        m.wall_decoder.register_forward_hook(lambda mod, inp, out, c=c: c.expand_as(out).clone())
        m.pair_decoder.register_forward_hook(lambda mod, inp, out: torch.zeros_like(out))
        got = m.target.std * (m(g).detach() + m.target.mean / m.target.std)  # the walls' share, m / frame^2
        expect = torch.zeros_like(got).index_add_(0, recv, sigma * want)
        torch.testing.assert_close(got, expect, atol=1e-9, rtol=1e-6)


@pytest.mark.parametrize("tilt", [0.0, 0.5])
def test_bounded_drag_takes_away_at_most_the_relative_motion(rng, tilt):
    """``bounded_drag``: whatever the decoded drag coefficients, each edge's drag (m / frame^2) is ``k_t u_t + k_n
    u_n`` on the raw relative displacement ``u`` with both k in (0, 1): it points along each part of ``u`` and is
    never longer, so it can stop a particle's motion relative to the wall but not reverse it. Saturated, it gives
    the particle the surface's coming motion (k = 1) or nothing (k = 0)."""
    (x, poses, meshes), slab = _slab_scene(rng, tilt)
    g = _graph(x, poses, meshes)
    recv = g.edges["ol"][0]
    n = _normals(slab, x[-1, recv].numpy())
    u = g.edges["ol"][2][:, 8:11]
    u_n = (u * n).sum(-1, keepdim=True) * n
    u_t = u - u_n
    m = _model(True, wall_force="normal", bounded_drag=True)
    m.pair_decoder.register_forward_hook(lambda mod, inp, out: torch.zeros_like(out))
    touched, counts = torch.unique(recv, return_counts=True)
    single = torch.isin(recv, touched[counts == 1])  # edges of particles with a single wall edge
    assert single.sum() > 5

    def drag(coef_fn):
        m.wall_decoder._forward_hooks.clear()
        m.wall_decoder.register_forward_hook(lambda mod, inp, out: coef_fn(out))
        a = m.target.std * (m(g).detach() + m.target.mean / m.target.std)  # the walls' share, m / frame^2
        return a[recv][single]

    # random (gamma = 0, delta_t, delta_n) of order 10: far outside the range a linear drag could be trusted with
    d = drag(lambda out: torch.cat([torch.zeros_like(out[:, :1]), 10 * torch.randn_like(out[:, 1:])], -1))
    for part in (u_t[single], u_n[single]):
        share = (d * part).sum(-1) / (part * part).sum(-1).clamp_min(1e-30)
        assert ((share > 0) & (share < 1)).all()  # along the part, and never longer than it
    saturated = {50.0: u, -50.0: torch.zeros_like(u)}
    for c, want in saturated.items():
        got = drag(lambda out, c=c: torch.cat([torch.zeros_like(out[:, :1]), torch.full_like(out[:, 1:], c)], -1))
        torch.testing.assert_close(got, want[single], atol=1e-12, rtol=1e-9)
    with pytest.raises(ValueError, match="set wall_force 'normal'"):
        _model(True, bounded_drag=True)


@pytest.mark.parametrize("tilt", [0.0, 0.5])
def test_coulomb_walls_hold_along_the_surface_no_harder_than_mu_times_the_push(rng, tilt):
    """``wall_force: coulomb`` with the decoder's (gamma, delta_t, delta_n, t) fixed and no drag: the push is gamma
    along the face normal; the hold is t's part along the face, kept whole while it is shorter than mu times the
    push, shortened to that length (its direction kept) when longer, and 0 where the wall pulls (gamma < 0)."""
    from fluidmanip.models.full import COULOMB_MU

    (x, poses, meshes), slab = _slab_scene(rng, tilt)
    g = _graph(x, poses, meshes)
    fresh = build_model("full", latent=8, steps=1, layers=1, liquid_dim=12, ll_dim=7, ol_dim=12, pairwise=True,
                        wall_force="coulomb")
    assert float(torch.nn.functional.softplus(fresh.mu.detach())) == pytest.approx(COULOMB_MU)
    m = _model(True, wall_force="coulomb")
    m.pair_decoder.register_forward_hook(lambda mod, inp, out: torch.zeros_like(out))
    recv = g.edges["ol"][0]
    n = _normals(slab, x[-1, recv].numpy())
    touched, counts = torch.unique(recv, return_counts=True)
    single = torch.isin(recv, touched[counts == 1])
    assert single.sum() > 5
    sigma = m.target.std.mean()
    mu = torch.nn.functional.softplus(m.mu).detach()
    t = torch.tensor(rng.normal(size=(len(recv), 3)))
    t_t = t - (t * n).sum(-1, keepdim=True) * n

    def walls(gamma, scale):
        coef = torch.cat([torch.full((len(recv), 1), gamma, dtype=torch.float64), torch.zeros((len(recv), 2), dtype=torch.float64),
                          scale * t], -1)
        m.wall_decoder._forward_hooks.clear()
        m.wall_decoder.register_forward_hook(lambda mod, inp, out: coef.clone())
        a = m.target.std * (m(g).detach() + m.target.mean / m.target.std)  # the walls' share, m / frame^2
        return a[recv][single]

    for gamma, scale in ((2.0, 0.01), (2.0, 100.0), (-2.0, 100.0)):
        a = walls(gamma, scale)
        normal = (a * n[single]).sum(-1, keepdim=True)
        torch.testing.assert_close(normal, torch.full_like(normal, sigma * gamma), atol=1e-9, rtol=1e-6)
        hold = a - normal * n[single]
        want = sigma * scale * t_t[single]
        if gamma < 0:
            want = torch.zeros_like(want)
        else:
            limit = mu * sigma * gamma
            want = want * torch.clamp(limit / want.norm(dim=-1, keepdim=True), max=1.0)
        torch.testing.assert_close(hold, want, atol=1e-9, rtol=1e-6)
    assert (walls(2.0, 100.0) - walls(2.0, 0.01)).norm(dim=-1).max() > 1e-4  # both regimes were reached
    big = walls(2.0, 100.0)
    assert torch.allclose((big - (big * n[single]).sum(-1, keepdim=True) * n[single]).norm(dim=-1), mu * sigma * 2.0)


@pytest.mark.parametrize("wall_force", ["normal", "coulomb"])
def test_wall_barrier_pushes_a_particle_out_of_the_solid_by_its_depth(rng, wall_force):
    """``wall_barrier``: with the decoder silent, a particle inside the slab is pushed along the face normal by its
    depth times the stiffness (1 / frame^2 at the start), one outside feels nothing; refused for free walls."""
    (x, poses, meshes), slab = _slab_scene(rng, 0.3)
    g = _graph(x, poses, meshes)
    m = _model(True, wall_force=wall_force, wall_barrier=True)
    with torch.no_grad():
        m.barrier.fill_(float(np.log(np.expm1(1.0))))
    m.pair_decoder.register_forward_hook(lambda mod, inp, out: torch.zeros_like(out))
    m.wall_decoder.register_forward_hook(lambda mod, inp, out: torch.zeros_like(out))
    recv = g.edges["ol"][0]
    touched, counts = torch.unique(recv, return_counts=True)
    single = torch.isin(recv, touched[counts == 1])
    sd = g.edges["ol"][2][:, 11]
    n = _normals(slab, x[-1, recv].numpy())
    g.edges["ol"][2][:, 8:11] = 0.0  # no relative motion: no drag either
    a = m.target.std * (m(g).detach() + m.target.mean / m.target.std)
    want = torch.clamp(-sd, min=0.0)[:, None] * n
    assert (sd[single] < 0).any() and (sd[single] > 0).any()
    torch.testing.assert_close(a[recv][single], want[single], atol=1e-9, rtol=1e-6)
    with pytest.raises(ValueError, match="set wall_force 'normal' or 'coulomb'"):
        _model(True, wall_barrier=True)


def test_a_normal_wall_cannot_hold_a_particle_on_a_slope(rng):
    """Whatever the weights, a still particle on a tilted face (no relative motion) feels wall forces along the
    face normal only, so gravity's component along the slope is left unbalanced; a free wall force has a
    tangential part."""
    (x, poses, meshes), slab = _slab_scene(rng, 0.5)
    x = x[-1:].expand(6, *x.shape[1:]).clone()  # at rest: no relative displacement
    g = _graph(x, poses, meshes)
    recv = g.edges["ol"][0]
    n = _normals(slab, x[-1, recv].numpy())
    for wall_force, tangential in (("normal", False), ("free", True)):
        m = _model(True, wall_force=wall_force, seed=3)
        m.pair_decoder.register_forward_hook(lambda mod, inp, out: torch.zeros_like(out))
        a = m.target.std * (m(g).detach() + m.target.mean / m.target.std)
        per = a[torch.unique(recv)]
        assert per.abs().max() > 1e-6
        touched = torch.unique(recv)
        one = torch.tensor([int((recv == k).sum()) == 1 for k in touched])  # particles with a single wall edge
        nk = torch.stack([n[recv == k][0] for k in touched])
        t_part = (per - (per * nk).sum(-1, keepdim=True) * nk)[one]
        assert (t_part.norm(dim=-1).max() > 1e-6 * per.norm(dim=-1).max()) == tangential


def test_normal_walls_need_pairwise_and_the_signed_features():
    with pytest.raises(ValueError, match="ol_dim 12"):
        build_model("full", latent=8, steps=1, layers=1, liquid_dim=12, ll_dim=7, ol_dim=11, pairwise=True, wall_force="normal")
    with pytest.raises(ValueError, match="'free', 'normal' or 'coulomb'"):
        build_model("full", latent=8, steps=1, layers=1, liquid_dim=12, ll_dim=7, ol_dim=12, pairwise=True, wall_force="glue")


def _head_graph(x, poses, meshes):
    """:func:`_graph` with the head as the last liquid feature (columns 1.5 spacings wide, as training uses)."""
    return build_graph(x, poses, meshes, 1.8 * S, 2.4 * S, invariant=True, surface_velocity=True,
                       gravity=torch.tensor(G, dtype=torch.float64), signed_walls=True, head_radius=1.5 * S,
                       head_norm=lattice_column(1.5))


@pytest.mark.parametrize("wall_force", ["free", "normal"])
def test_head_scaled_pushes_grow_by_the_head(rng, wall_force):
    """``head_scaled`` with the decoders' outputs fixed: a pair's alpha is ``a + b (h_i + h_j) / 2`` and a wall's
    push ``c + d h_i``, with the head re-derived here from the positions; the pair forces still cancel."""
    (x, poses, meshes), slab = _slab_scene(rng, 0.3, n=40)
    g = _head_graph(x, poses, meshes)
    head = liquid_head(x[-1], torch.tensor(G, dtype=torch.float64), 1.5 * S, lattice_column(1.5))
    assert head.max() > 1.0 and head.min() < 0.1  # some particles lie under others, some on top
    torch.testing.assert_close(g.nodes["liquid"][:, -1], head)
    m = _model(True, wall_force=wall_force, head_scaled=True, liquid_dim=13)
    recv, send = g.edges["ll"][:2]
    ol_recv = g.edges["ol"][0]
    off = x[-1, send] - x[-1, recv]
    d = off / off.norm(dim=1, keepdim=True)
    base = m.target.mean / m.target.std
    # pairs: (a, b, beta) = (0, 1, 0) gives alpha = the pair's mean head; walls silent
    m.wall_decoder.register_forward_hook(lambda mod, inp, out: torch.zeros_like(out))
    hook = m.pair_decoder.register_forward_hook(
        lambda mod, inp, out: torch.tensor([0.0, 1.0, 0.0], dtype=out.dtype).expand_as(out).clone())
    got = m(g).detach() + base
    want = torch.zeros_like(got).index_add_(0, recv, 0.5 * (head[recv] + head[send])[:, None] * d)
    torch.testing.assert_close(got, want, atol=1e-9, rtol=1e-9)
    assert got.abs().max() > 0.5 and got.sum(0).abs().max() < 1e-9  # they push, and cancel
    hook.remove()
    # walls: only the push's part per layer of head set; pairs silent
    m.pair_decoder.register_forward_hook(lambda mod, inp, out: torch.zeros_like(out))
    m.wall_decoder._forward_hooks.clear()
    if wall_force == "free":
        w = torch.tensor([0.0, 0.0, 0.0, 0.2, -0.1, 0.3], dtype=torch.float64)
        per_edge = head[ol_recv][:, None] * w[3:]
    else:
        w = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=torch.float64)  # (c, delta_t, delta_n, d)
        n = _normals(slab, x[-1, ol_recv].numpy())
        per_edge = m.target.std.mean() * head[ol_recv][:, None] * n / m.target.std
    m.wall_decoder.register_forward_hook(lambda mod, inp, out: w.expand_as(out).clone())
    got = m(g).detach() + base
    want = torch.zeros_like(got).index_add_(0, ol_recv, per_edge)
    torch.testing.assert_close(got, want, atol=1e-9, rtol=1e-9)
    assert (head[ol_recv] > 0.5).any()  # some wall edges carry a head


def test_head_scaled_decoders_and_its_need_for_pairs():
    m = build_model("full", latent=8, steps=1, layers=1, liquid_dim=13, ll_dim=7, ol_dim=12, pairwise=True,
                    head_scaled=True)
    assert m.pair_decoder.net[-1].out_features == 3 and m.wall_decoder.net[-1].out_features == 6
    m = build_model("full", latent=8, steps=1, layers=1, liquid_dim=13, ll_dim=7, ol_dim=12, pairwise=True,
                    head_scaled=True, wall_force="normal")
    assert m.wall_decoder.net[-1].out_features == 4
    with pytest.raises(ValueError, match="set pairwise"):
        build_model("full", latent=8, steps=1, layers=1, liquid_dim=13, ll_dim=7, ol_dim=12, head_scaled=True)


def test_acceleration_skip_adds_the_weighted_lags_and_leaves_free_fall_alone(rng):
    """``acceleration_skip``: the output gains ``sum_l w_l (a - g)_l / std``, the lags read raw off the liquid
    features; a falling block and a lone drop still fall at exactly g whatever the weights, but a drop kicked
    once keeps part of the kick."""
    x, poses, meshes = _cluster(rng)
    g = _graph(x, poses, meshes)
    base = _model(True)
    m = _model(True, acceleration_skip=4)
    m.load_state_dict(base.state_dict(), strict=False)  # the same network, plus the skip
    with torch.no_grad():
        m.acc_skip.copy_(torch.tensor([0.9, -0.3, 0.2, 0.05], dtype=torch.float64))
    lags = g.nodes["liquid"][:, :12].reshape(-1, 4, 3)
    vel = x[1:] - x[:-1]
    true_lags = torch.stack([vel[-1 - k] - vel[-2 - k] - torch.tensor(G, dtype=torch.float64) for k in range(4)], 1)
    torch.testing.assert_close(lags.to(torch.float64), true_lags, rtol=1e-5, atol=1e-9)  # newest first, minus gravity
    lags = lags.to(torch.float64)
    want = base(g).detach() + (0.9 * lags[:, 0] - 0.3 * lags[:, 1] + 0.2 * lags[:, 2] + 0.05 * lags[:, 3]) / m.target.std
    torch.testing.assert_close(m(g).detach(), want, atol=1e-9, rtol=1e-9)
    settings = GraphSettings(r_liquid=1.8 * S, r_object=2.4 * S, invariant=True, surface_velocity=True, gravity=G,
                             signed_walls=True)
    sim = LearnedSimulator(m, settings)
    assert abs(free_fall(sim, S)["acceleration_over_g"] - 1.0) < 1e-6
    drop = lone_drop(sim, S)
    assert abs(drop["excess_over_g"]) < 1e-5
    # what the term does keep: a kick in a drop's history, through the weights (a pairwise network alone forgets it)
    assert drop["memory"] > 0.1 and abs(lone_drop(LearnedSimulator(base, settings), S)["memory"]) < 1e-5


def test_acceleration_skip_init_spreads_the_sum_over_the_lags_and_holds_a_resting_particle(rng):
    """``acceleration_skip_init``: the weights start at sum / lags each. With a sum of 1 and the rest of the network
    silent, a particle whose every lag is its support ``-g`` (at rest) predicts exactly that support again."""
    m = build_model("full", latent=8, steps=1, layers=1, liquid_dim=12, ll_dim=7, ol_dim=12, pairwise=True,
                    acceleration_skip=4, acceleration_skip_init=1.0)
    torch.testing.assert_close(m.acc_skip.detach(), torch.full((4,), 0.25))
    assert build_model("full", latent=8, steps=1, layers=1, liquid_dim=12, ll_dim=7, ol_dim=12, pairwise=True,
                       acceleration_skip=3).acc_skip.abs().sum() == 0  # the default: free fall at the start
    with pytest.raises(ValueError, match="set acceleration_skip"):
        build_model("full", latent=8, steps=1, layers=1, liquid_dim=12, ll_dim=7, ol_dim=12, pairwise=True,
                    acceleration_skip_init=1.0)
    x, poses, meshes = _cluster(rng)
    g = _graph(x, poses, meshes)
    m = _model(True, acceleration_skip=4)
    base = _model(True)
    m.load_state_dict(base.state_dict(), strict=False)
    with torch.no_grad():  # _model perturbs every parameter; the weights as acceleration_skip_init=1 leaves them
        m.acc_skip.fill_(0.25)
    support = -torch.tensor(G, dtype=torch.float64)
    g.nodes["liquid"][:, :12] = support.repeat(4).to(g.nodes["liquid"].dtype)  # every lag: a = 0, so a - g = -g
    torch.testing.assert_close(m(g).detach() - base(g).detach(),
                               (support / m.target.std).expand(len(g.nodes["liquid"]), 3), atol=1e-9, rtol=1e-6)


def test_acceleration_skip_clip_shortens_long_lags_and_keeps_short_ones(rng):
    """``acceleration_skip_clip``: the skip reads each lag at most ``clip`` long, in its own direction, so a landing's
    kick of 10 g returns as 1.5 g; a support of 1 g is read whole."""
    x, poses, meshes = _cluster(rng)
    g = _graph(x, poses, meshes)
    clip = 1.5 * 9.81 / 3600
    base = _model(True)
    m = _model(True, acceleration_skip=4, acceleration_skip_clip=clip)
    m.load_state_dict(base.state_dict(), strict=False)
    with torch.no_grad():
        m.acc_skip.copy_(torch.tensor([0.4, 0.3, 0.2, 0.1]))
    n = len(g.nodes["liquid"])
    lags = torch.tensor(rng.normal(size=(n, 4, 3)))
    lags = lags / lags.norm(dim=-1, keepdim=True) * torch.tensor(rng.uniform(0.2, 10, (n, 4, 1))) * (9.81 / 3600)
    g.nodes["liquid"][:, :12] = lags.reshape(n, 12).to(g.nodes["liquid"].dtype)
    length = lags.norm(dim=-1, keepdim=True)
    read = torch.where(length > clip, lags * clip / length, lags)
    assert (length > clip).any() and (length < clip).any()
    want = torch.einsum("l,nlc->nc", m.acc_skip.detach(), read) / m.target.std
    torch.testing.assert_close(m(g).detach() - base(g).detach(), want, atol=1e-9, rtol=1e-6)
    with pytest.raises(ValueError, match="set acceleration_skip"):
        _model(True, acceleration_skip_clip=clip)


def test_acceleration_skip_gate_starts_open_scales_the_skip_and_leaves_free_fall_alone(rng):
    """``acceleration_skip_gate``: the skip term is multiplied per particle by ``sigmoid(gate + GATE_OFFSET)``; a gate
    decoder at 0 keeps 98 % of it, one at -50 drops it, and a lone drop (every lag 0) falls at g whatever the gate."""
    from fluidmanip.models.full import GATE_OFFSET

    x, poses, meshes = _cluster(rng)
    g = _graph(x, poses, meshes)
    base = _model(True)
    ungated = _model(True, acceleration_skip=4)
    gated = _model(True, acceleration_skip=4, acceleration_skip_gate=True)
    for m in (ungated, gated):
        m.load_state_dict(base.state_dict(), strict=False)
        with torch.no_grad():
            m.acc_skip.copy_(torch.tensor([0.4, 0.2, 0.1, 0.05]))
    skip = (ungated(g) - base(g)).detach()
    assert skip.abs().max() > 1e-3
    for level, share in ((0.0, torch.sigmoid(torch.tensor(GATE_OFFSET))), (-50.0, 0.0)):
        gated.skip_gate._forward_hooks.clear()
        gated.skip_gate.register_forward_hook(lambda mod, inp, out, c=level: torch.full_like(out, c))
        torch.testing.assert_close((gated(g) - base(g)).detach(), share * skip, atol=1e-9, rtol=1e-6)
    gated.skip_gate._forward_hooks.clear()
    gated.skip_gate.register_forward_hook(lambda mod, inp, out: 3 * torch.randn_like(out))  # any gate at all
    settings = GraphSettings(r_liquid=1.8 * S, r_object=2.4 * S, surface_velocity=True, invariant=True,
                             gravity=G, signed_walls=True)
    assert abs(lone_drop(LearnedSimulator(gated, settings), S)["excess_over_g"]) < 1e-5
    with pytest.raises(ValueError, match="set acceleration_skip"):
        _model(True, acceleration_skip_gate=True)


def test_acceleration_skip_smooth_reads_the_lags_averaged_over_neighbours(rng):
    """``acceleration_skip_smooth``: the skip reads each lag as the mean over the particle and its ``ll`` neighbours, so
    a support shared by every particle passes whole and one particle's kick is spread thin."""
    x, poses, meshes = _cluster(rng)
    g = _graph(x, poses, meshes)
    base = _model(True)
    m = _model(True, acceleration_skip=4, acceleration_skip_smooth=True)
    m.load_state_dict(base.state_dict(), strict=False)
    with torch.no_grad():
        m.acc_skip.copy_(torch.tensor([0.4, 0.3, 0.2, 0.1]))
    n = len(g.nodes["liquid"])
    lags = torch.tensor(rng.normal(size=(n, 4, 3))) * 1e-3
    g.nodes["liquid"][:, :12] = lags.reshape(n, 12).to(g.nodes["liquid"].dtype)
    recv, send = g.edges["ll"][:2]
    assert recv.numel() > n
    want = torch.zeros_like(lags)
    for i in range(n):
        group = torch.cat([torch.tensor([i]), send[recv == i]])
        want[i] = lags[group].mean(0)
    expect = torch.einsum("l,nlc->nc", m.acc_skip.detach(), want) / m.target.std
    torch.testing.assert_close(m(g).detach() - base(g).detach(), expect, atol=1e-9, rtol=1e-6)
    g.nodes["liquid"][:, :12] = torch.tensor([0.0, 0.0, 2.7e-3]).repeat(4)  # a shared support passes whole
    torch.testing.assert_close(m(g).detach() - base(g).detach(),
                               (torch.tensor([0.0, 0.0, 2.7e-3]) / m.target.std).expand(n, 3), atol=1e-9, rtol=1e-6)
    with pytest.raises(ValueError, match="set acceleration_skip"):
        _model(True, acceleration_skip_smooth=True)


def test_acceleration_skip_needs_lags():
    with pytest.raises(ValueError, match="acceleration_skip must lie in 0 .. 4"):
        build_model("full", latent=8, steps=1, layers=1, liquid_dim=12, ll_dim=7, ol_dim=12, pairwise=True,
                    acceleration_skip=5)
    assert build_model("full", latent=8, steps=1, layers=1, liquid_dim=12, ll_dim=7, ol_dim=12).acc_skip is None


@pytest.mark.parametrize("kw", [{}, {"wall_force": "normal", "bounded_drag": True, "acceleration_skip": 4},
                                {"wall_force": "coulomb", "wall_barrier": True, "acceleration_skip": 4},
                                {"linear_skip": True}])
def test_the_parts_sum_to_the_output_and_leave_it_alone(rng, kw):
    """``forward(g, parts)``: the terms' shares (m / frame^2) add up to ``std * output``, the walls' push, drag and
    hold add up to the walls' share, and asking for them changes no output."""
    (x, poses, meshes), slab = _slab_scene(rng, 0.3)
    g = _graph(x, poses, meshes)
    m = _model(True, **kw)
    parts = {}
    out = m(g, parts).detach()
    torch.testing.assert_close(out, m(g).detach(), rtol=0, atol=0)
    total = sum(p for k, p in parts.items() if k not in ("push", "drag", "hold"))
    torch.testing.assert_close(total.detach(), out * m.target.std, atol=1e-12, rtol=1e-9)
    if "push" in parts:
        torch.testing.assert_close((parts["push"] + parts["drag"] + parts["hold"]).detach(), parts["walls"].detach(),
                                   atol=1e-12, rtol=1e-9)
        assert parts["push"].abs().max() > 0
    assert ("skip" in parts) == ("acceleration_skip" in kw) and ("linear" in parts) == ("linear_skip" in kw)
    plain = _model(False)
    parts = {}
    torch.testing.assert_close((plain(g, parts) * plain.target.std).detach(), parts["decoder"].detach())


def test_support_memory_adds_the_weighted_pushes_and_leaves_free_fall_alone(rng):
    """``support_memory``: the output gains ``(w_p pairs + w_w walls) / std`` read raw off the six memory columns; a
    falling block and a lone drop still fall at exactly g, and a drop kicked once keeps nothing of it (no wall, no
    memory)."""
    (x, poses, meshes), _ = _slab_scene(rng, 0.3)
    g = build_graph(x, poses, meshes, 1.8 * S, 2.4 * S, invariant=True, surface_velocity=True,
                    gravity=torch.tensor(G, dtype=torch.float64), signed_walls=True, support_memory=True)
    assert g.nodes["liquid"].shape[1] == 18
    fresh = build_model("full", latent=8, steps=1, layers=1, liquid_dim=18, ll_dim=7, ol_dim=12, pairwise=True,
                        support_memory=12, support_memory_init=0.5)
    torch.testing.assert_close(fresh.memory.detach(), torch.tensor([0.5, 0.5]))
    base = _model(True, liquid_dim=18)
    m = _model(True, liquid_dim=18, support_memory=12)
    m.load_state_dict({k: v for k, v in base.state_dict().items()}, strict=False)
    with torch.no_grad():
        m.memory.copy_(torch.tensor([0.7, -0.4], dtype=torch.float64))
    mem = g.nodes["liquid"][:, 12:18]
    assert float(mem[:, :3].abs().max()) > 0 and float(mem[:, 3:].abs().max()) > 0  # pairs and walls carry some
    want = base(g).detach() + (0.7 * mem[:, :3] - 0.4 * mem[:, 3:]) / m.target.std
    torch.testing.assert_close(m(g).detach(), want, atol=1e-9, rtol=1e-9)
    parts = {}
    out = m(g, parts).detach()
    torch.testing.assert_close(sum(parts.values()).detach(), out * m.target.std, atol=1e-12, rtol=1e-9)
    torch.testing.assert_close(parts["memory"].detach(), 0.7 * mem[:, :3] - 0.4 * mem[:, 3:])
    settings = GraphSettings(r_liquid=1.8 * S, r_object=2.4 * S, invariant=True, surface_velocity=True, gravity=G,
                             signed_walls=True, support_memory=True, memory_clip=1.5 * 9.81 / 3600)
    sim = LearnedSimulator(m, settings)
    assert abs(free_fall(sim, S)["acceleration_over_g"] - 1.0) < 1e-6
    drop = lone_drop(sim, S)
    assert abs(drop["excess_over_g"]) < 1e-5 and abs(drop["memory"]) < 1e-5
    with pytest.raises(ValueError, match="support_memory is the first of six"):
        _model(True, liquid_dim=18, support_memory=13)
