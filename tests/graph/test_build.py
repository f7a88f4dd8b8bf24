import numpy as np
import torch
import trimesh

from fluidmanip.geometry import pose
from fluidmanip.graph.build import SceneMeshes, batch_graphs, build_graph

S = 0.006


def scene(rng, dtype=torch.float64):
    cup = trimesh.creation.box([0.1, 0.1, 0.1])
    stick = trimesh.creation.cylinder(radius=0.008, height=0.15, sections=12)
    meshes = SceneMeshes.from_arrays([(cup.vertices, cup.faces), (stick.vertices, stick.faces)], [False, True], dtype=dtype)
    base = rng.uniform(-0.03, 0.03, (200, 3)) + [0, 0, 0.06]
    drift = rng.normal(scale=0.001, size=(6, 200, 3)).cumsum(0)
    positions = torch.tensor(base[None] + drift, dtype=dtype)
    poses = np.zeros((6, 2, 7))
    poses[:, 0] = pose.make_pose([0, 0, 0.0])
    for t in range(6):
        poses[t, 1] = pose.make_pose([0.02 + 0.003 * t, 0.0, 0.1], pose.quat_from_axis_angle([1, 1, 0], 0.05 * t))
    return positions, torch.tensor(poses, dtype=dtype), meshes


def feats(g):
    out = dict(g.nodes)
    for k, (r, s, f) in g.edges.items():
        out[k] = f
        out[k + "_idx"] = torch.stack([r, s])
    return out


def test_features_are_translation_invariant(rng):
    x, u, meshes = scene(rng)
    a = feats(build_graph(x, u, meshes, 1.5 * S, 2.4 * S))
    shift = torch.tensor([0.3, -1.2, 0.7], dtype=x.dtype)
    u2 = u.clone()
    u2[..., :3] += shift
    b = feats(build_graph(x + shift, u2, meshes, 1.5 * S, 2.4 * S))
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], atol=1e-9, rtol=0)
    assert a["ll"].shape[0] > 0 and a["ol"].shape[0] > 0 and a["om"].shape[0] > 0


def test_rotating_the_scene_rotates_vectors_and_keeps_norms(rng):
    x, u, meshes = scene(rng)
    g = build_graph(x, u, meshes, 1.5 * S, 2.4 * S)
    qr = pose.quat_from_axis_angle([0.3, -0.5, 0.8], 0.9)
    R = torch.tensor(pose.quat_to_matrix(qr), dtype=x.dtype)
    u_np = u.numpy()
    u2 = torch.tensor(pose.compose(np.broadcast_to(np.r_[0, 0, 0, qr], u_np.shape), u_np), dtype=x.dtype)
    g2 = build_graph(x @ R.T, u2, meshes, 1.5 * S, 2.4 * S)
    rot = lambda f: (f.reshape(f.shape[0], -1, 3) @ R.T).reshape(f.shape[0], -1)
    torch.testing.assert_close(g2.nodes["liquid"], rot(g.nodes["liquid"]), atol=1e-9, rtol=0)
    torch.testing.assert_close(g2.nodes["object"][:, :30], rot(g.nodes["object"][:, :30]), atol=1e-9, rtol=0)
    torch.testing.assert_close(g2.nodes["object"][:, 30:], g.nodes["object"][:, 30:])
    torch.testing.assert_close(g2.nodes["mesh"][:, :15], rot(g.nodes["mesh"][:, :15]), atol=1e-9, rtol=0)
    for k in ("ll", "om", "mo"):
        r1, s1, f1 = g.edges[k]
        r2, s2, f2 = g2.edges[k]
        o1, o2 = np.lexsort((s1.numpy(), r1.numpy())), np.lexsort((s2.numpy(), r2.numpy()))
        torch.testing.assert_close(f2[o2][:, :3], f1[o1][:, :3] @ R.T, atol=1e-9, rtol=0)
        torch.testing.assert_close(f2[o2][:, 3], f1[o1][:, 3], atol=1e-9, rtol=0)
    f1, f2 = g.edges["ol"][2], g2.edges["ol"][2]
    torch.testing.assert_close(f2[:, :6], rot(f1[:, :6]), atol=1e-9, rtol=0)
    torch.testing.assert_close(f2[:, 6:], f1[:, 6:], atol=1e-9, rtol=0)


def test_closest_point_gradients_match_finite_differences(rng):
    x, u, meshes = scene(rng)
    x = x.requires_grad_(True)
    u = u.requires_grad_(True)

    def loss(xx, uu):
        g = build_graph(xx, uu, meshes, 1.5 * S, 2.4 * S, surface_velocity=True)
        w = torch.linspace(0.5, 1.5, g.edges["ol"][2].shape[1], dtype=xx.dtype)
        return (g.edges["ol"][2] * w).sum() + g.nodes["object"].pow(2).sum() + g.edges["om"][2].sum()

    base = loss(x, u)
    gx, gu = torch.autograd.grad(base, (x, u))
    # Probe particles that have a liquid-object edge (to the cup and to the stick): elsewhere the
    # gradient of the ol features is 0 and so is the finite difference, which checks nothing.
    r, s, _ = build_graph(x.detach(), u.detach(), meshes, 1.5 * S, 2.4 * S).edges["ol"]
    cup, stick = int(r[s == 0][0]), int(r[s == 1][0])
    eps = 1e-7
    checked = 0
    for idx in [(5, cup, 0), (5, stick, 2), (5, cup, 1), (4, stick, 0)]:
        d = torch.zeros_like(x)
        d[idx] = eps
        fd = (loss(x + d, u) - loss(x - d, u)) / (2 * eps)
        torch.testing.assert_close(gx[idx], fd, atol=1e-5, rtol=1e-4)
        assert abs(float(fd.detach())) > 1e-3  # the loss's weights make every probed gradient O(1)
        checked += 1
    for idx in [(5, 1, 0), (5, 1, 2), (5, 1, 4), (5, 1, 6), (4, 1, 3)]:
        d = torch.zeros_like(u)
        d[idx] = eps
        fd = (loss(x, u + d) - loss(x, u - d)) / (2 * eps)
        torch.testing.assert_close(gu[idx], fd, atol=1e-5, rtol=1e-4)
        checked += 1
    assert gu[5, 1].abs().sum() > 0 and checked == 9


def test_batched_graph_equals_separate_graphs(rng):
    x, u, meshes = scene(rng)
    g1 = build_graph(x, u, meshes, 1.5 * S, 2.4 * S)
    g2 = build_graph(x[:, :120] + 0.001, u, meshes, 1.5 * S, 2.4 * S)
    b = batch_graphs([g1, g2])
    n1 = g1.num_liquid
    assert b.sizes["liquid"] == [n1, 120]
    torch.testing.assert_close(b.nodes["liquid"][n1:], g2.nodes["liquid"])
    r, s, f = b.edges["ll"]
    second = r >= n1
    torch.testing.assert_close(r[second] - n1, g2.edges["ll"][0])
    torch.testing.assert_close(s[second] - n1, g2.edges["ll"][1])
    r, s, f = b.edges["ol"]
    second = r >= n1
    torch.testing.assert_close(s[second] - 2, g2.edges["ol"][1])


def test_hand_counted_tiny_scene():
    box = trimesh.creation.box([0.1, 0.1, 0.1])  # faces at +-0.05
    meshes = SceneMeshes.from_arrays([(box.vertices, box.faces)], [True], dtype=torch.float64)
    # Three particles on a line 5 mm apart near the +x face, one far away.
    pts = torch.tensor([[0.056, 0, 0], [0.061, 0, 0], [0.066, 0, 0], [0.3, 0, 0]], dtype=torch.float64)
    positions = pts.expand(6, 4, 3).clone()
    poses = torch.tensor(np.tile(pose.IDENTITY, (6, 1, 1)), dtype=torch.float64)
    g = build_graph(positions, poses, meshes, 0.0055, 0.0125)
    assert sorted(zip(*[t.tolist() for t in g.edges["ll"][:2]])) == [(0, 1), (1, 0), (1, 2), (2, 1)]
    r, s, f = g.edges["ol"]
    assert r.tolist() == [0, 1] and s.tolist() == [0, 0]  # surface within 12.5 mm of particles 0 and 1 only
    torch.testing.assert_close(f[:, 0], torch.tensor([-0.006, -0.011], dtype=torch.float64))
    assert g.nodes["mesh"].shape == (8, 17) and g.edges["om"][0].numel() == 8 and g.nodes["object"].shape == (1, 32)
    ablated = build_graph(positions, poses, meshes, 0.0055, 0.0125, mesh_nodes=False)
    assert ablated.nodes["mesh"].shape[0] == 0 and ablated.edges["mo"][0].numel() == 0


def test_surface_velocity_of_a_spinning_body():
    """Liquid at rest next to a drum spinning about its axis: the feature is w x r at the closest point."""
    drum = trimesh.creation.cylinder(radius=0.07, height=0.1, sections=64)
    meshes = SceneMeshes.from_arrays([(drum.vertices, drum.faces)], [True], dtype=torch.float64)
    w = 0.05  # rad per frame (3 rad/s at 60 fps) about z through the origin
    poses = np.stack([pose.make_pose([0, 0, 0], pose.quat_from_axis_angle([0, 0, 1], w * t)) for t in range(6)])[:, None]
    ang = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    pts = np.stack([0.076 * np.cos(ang), 0.076 * np.sin(ang), np.zeros_like(ang)], -1)
    positions = torch.tensor(np.broadcast_to(pts, (6, 40, 3)).copy())
    g = build_graph(positions, torch.tensor(poses), meshes, 0.009, 0.0144, mesh_nodes=False, surface_velocity=True)
    r, s, f = g.edges["ol"]
    assert r.numel() == 40
    c = positions[-1][r] + f[:, :3]
    expected = np.cross([0, 0, w], c.numpy())
    # Finite rotation by w per frame: the chord differs from w x r by O(w^2).
    np.testing.assert_allclose(f[:, 8:].numpy(), expected, atol=0.07 * w * w + 1e-9)
    assert np.abs(f[:, 8:].numpy()).max() > 0.8 * w * 0.07
    # Without spin the feature vanishes, whatever the particles do.
    still = np.broadcast_to(poses[:1], poses.shape).copy()
    g0 = build_graph(positions, torch.tensor(still), meshes, 0.009, 0.0144, mesh_nodes=False, surface_velocity=True)
    np.testing.assert_allclose(g0.edges["ol"][2][:, 8:].numpy(), 0.0, atol=1e-12)
