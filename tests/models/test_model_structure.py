"""The networks' building blocks and layout by hand: layer shapes, the paper's defaults, normalizers, scatter sums,
and which updates each processor block builds."""

import pytest
import torch
from torch import nn

from fluidmanip.models.full import EDGE_DIMS, NODE_DIMS, FullModel
from fluidmanip.models.mlp import MLP, EdgeMLP, Normalizer, scatter_sum


def _layout(seq: nn.Sequential) -> list:
    out = []
    for m in seq:
        if isinstance(m, nn.Linear):
            out.append(("linear", m.in_features, m.out_features))
        elif isinstance(m, nn.LayerNorm):
            out.append(("norm", m.normalized_shape[0]))
        else:
            out.append(type(m).__name__)
    return out


def test_mlp_layers():
    assert _layout(MLP(5, 3, hidden=4, layers=2).net) == [("linear", 5, 4), "ReLU", ("linear", 4, 4), "ReLU",
                                                          ("linear", 4, 3), ("norm", 3)]
    assert _layout(MLP(5, 3, hidden=4, layers=1, norm=False).net) == [("linear", 5, 4), "ReLU", ("linear", 4, 3)]
    # The paper's MLPs: two hidden layers of 128 units, LayerNorm on the output.
    assert _layout(MLP(5, 3).net) == [("linear", 5, 128), "ReLU", ("linear", 128, 128), "ReLU", ("linear", 128, 3),
                                      ("norm", 3)]


def test_edge_mlp_layers_and_its_split_first_layer_by_hand():
    m = EdgeMLP(2, 3, 4, 5, hidden=6, layers=3)
    assert m.split is True and (m.first.in_features, m.first.out_features) == (9, 6)
    assert _layout(m.rest) == ["ReLU", ("linear", 6, 6), "ReLU", ("linear", 6, 6), "ReLU", ("linear", 6, 5), ("norm", 5)]
    d = EdgeMLP(2, 3, 4, 5)
    assert d.split is True and d.first.out_features == 128
    assert _layout(d.rest) == ["ReLU", ("linear", 128, 128), "ReLU", ("linear", 128, 5), ("norm", 5)]
    torch.manual_seed(0)
    e, vr, vs = torch.randn(4, 2), torch.randn(3, 3), torch.randn(2, 4)
    recv, send = torch.tensor([0, 2, 2, 1]), torch.tensor([1, 0, 1, 1])
    expected = m.rest(m.first(torch.cat([e, vr[recv], vs[send]], -1)))
    torch.testing.assert_close(m(e, vr, vs, recv, send), expected)


def test_normalizer_by_hand():
    n = Normalizer(3)
    assert n.eps == 1e-8
    torch.testing.assert_close(n(torch.tensor([[1.0, -2.0, 3.0]])), torch.tensor([[1.0, -2.0, 3.0]]))  # identity at first
    n.set(torch.tensor([1.0, 2.0, -1.0]), torch.tensor([2.0, 0.0, 0.5]))
    torch.testing.assert_close(n.std, torch.tensor([2.0, 1e-8, 0.5]))  # a constant feature's std is floored
    torch.testing.assert_close(n.mean, torch.tensor([1.0, 2.0, -1.0]))
    x = torch.tensor([[5.0, 2.0, 0.0]])
    torch.testing.assert_close(n(x), torch.tensor([[2.0, 0.0, 2.0]]))
    torch.testing.assert_close(n.inverse(torch.tensor([[2.0, 3.0, 2.0]])), torch.tensor([[5.0, 2.0 + 3e-8, 0.0]]))
    assert Normalizer(2, eps=0.1).eps == 0.1
    names = dict(n.named_buffers())
    assert set(names) == {"mean", "std"}  # saved with the model


def test_scatter_sum_by_hand():
    src = torch.tensor([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    out = scatter_sum(src, torch.tensor([2, 0, 2]), 4)
    torch.testing.assert_close(out, torch.tensor([[3.0, 4.0], [0.0, 0.0], [6.0, 8.0], [0.0, 0.0]]))
    assert out.dtype == src.dtype


def _parts(model: FullModel) -> list[set]:
    return [set(blk.keys()) for blk in model.blocks]


def test_full_model_layout():
    """Every block updates the liquid; objects (and their mo edges) all but the last; mesh nodes (and om edges) all
    but the last two. The encoders read the feature widths of the graph."""
    m = FullModel(latent=4, steps=4, layers=1)
    full = {"ll", "ol", "om", "mo", "liquid", "mesh", "object"}
    assert _parts(m) == [full, full, {"ll", "ol", "mo", "liquid", "object"}, {"ll", "ol", "liquid"}]
    assert m.mesh_nodes and m.update_objects and m.skip is None
    assert m.node_sets == ["liquid", "object", "mesh"] and m.edge_sets == ["ll", "ol", "om", "mo"]
    for k, d in {**NODE_DIMS, **EDGE_DIMS}.items():
        enc = m.node_enc[k] if k in NODE_DIMS else m.edge_enc[k]
        assert _layout(enc.net) == [("linear", d, 4), "ReLU", ("linear", 4, 4), ("norm", 4)], k
        assert m.in_norm[k].mean.shape == (d,)
    assert m.target.mean.shape == (3,)
    assert _layout(m.decoder.net) == [("linear", 4, 4), "ReLU", ("linear", 4, 3)]  # no norm on the output
    hidden = ["ReLU", ("linear", 4, 4), ("norm", 4)]
    assert _layout(m.blocks[0]["liquid"].net) == [("linear", 12, 4)] + hidden  # [v_l, sum of ll, sum of ol]
    assert _layout(m.blocks[0]["mesh"].net) == _layout(m.blocks[1]["object"].net) == [("linear", 8, 4)] + hidden
    for blk in m.blocks:
        for k in set(blk.keys()) & {"ll", "ol", "om", "mo"}:
            assert isinstance(blk[k], EdgeMLP) and blk[k].split is True
            assert (blk[k].first.in_features, blk[k].first.out_features) == (12, 4) and _layout(blk[k].rest) == hidden
    # Other feature widths, and no mesh nodes (the Ablated model): no mesh or object updates at all.
    w = FullModel(latent=4, steps=3, layers=1, mesh_nodes=False, ol_dim=11, liquid_dim=12, ll_dim=7, split_first_layer=False)
    assert _parts(w) == [{"ll", "ol", "liquid"}] * 3 and not w.mesh_nodes and not w.update_objects
    assert w.node_sets == ["liquid", "object"] and w.edge_sets == ["ll", "ol"]
    assert [w.node_enc[k].net[0].in_features for k in ("liquid", "object")] == [12, NODE_DIMS["object"]]
    assert [w.edge_enc[k].net[0].in_features for k in ("ll", "ol")] == [7, 11]
    assert w.blocks[0]["ll"].split is False and w.blocks[2]["ol"].split is False
    # Mesh nodes without object updates: mesh updates where they reach the liquid, no object updates.
    assert _parts(FullModel(latent=4, steps=3, layers=1, update_objects=False)) == [
        {"ll", "ol", "om", "liquid", "mesh"}, {"ll", "ol", "liquid"}, {"ll", "ol", "liquid"}]
    # Two blocks: no block reads om, so it has no encoder or normalizer either.
    two = FullModel(latent=4, steps=2, layers=1)
    assert "om" not in two.edge_sets and "om" not in two.edge_enc and "om" not in two.in_norm
    skip = FullModel(latent=4, steps=2, layers=1, linear_skip=True, liquid_dim=12, ol_dim=11)
    assert (skip.skip["liquid"].in_features, skip.skip["ol"].in_features) == (12, 11)
    assert skip.skip["liquid"].bias is None and float(skip.skip["ol"].weight.abs().sum()) == 0.0


def test_full_model_defaults_are_the_papers():
    m = FullModel()
    assert len(m.blocks) == 10 and m.mesh_nodes and m.update_objects and m.skip is None
    assert _layout(m.node_enc["liquid"].net) == [("linear", 15, 128), "ReLU", ("linear", 128, 128), "ReLU",
                                                 ("linear", 128, 128), ("norm", 128)]
    assert m.edge_enc["ol"].net[0].in_features == 8 and m.edge_enc["ll"].net[0].in_features == 4
    assert m.blocks[0]["ll"].split and m.blocks[0]["ll"].first.out_features == 128


def _forward_by_hand(m: FullModel, g) -> torch.Tensor:
    """Encode, then per block: each edge set's MLP on [e, v_recv, v_send] (concatenated), the node updates on their
    latents and the sums of their incoming messages, residual updates of nodes and edges (eqs. 2-8); decode."""
    v = {k: m.node_enc[k](m.in_norm[k](g.nodes[k])) for k in m.node_sets}
    e = {k: m.edge_enc[k](m.in_norm[k](g.edges[k][2])) for k in m.edge_sets}
    for blk in m.blocks:
        msg = {}
        for k in m.edge_sets:
            if k in blk:
                recv, send, _ = g.edges[k]
                rset, sset = g.ends[k]
                msg[k] = blk[k].rest(blk[k].first(torch.cat([e[k], v[rset][recv], v[sset][send]], -1)))

        def incoming(k, nset):
            return torch.zeros(v[nset].shape[0], msg[k].shape[1]).index_add(0, g.edges[k][0], msg[k])

        new = {"liquid": v["liquid"] + blk["liquid"](torch.cat([v["liquid"], incoming("ll", "liquid"), incoming("ol", "liquid")], -1))}
        for nset, eset in (("mesh", "om"), ("object", "mo")):
            if nset in blk:
                new[nset] = v[nset] + blk[nset](torch.cat([v[nset], incoming(eset, nset)], -1))
        v = {**v, **new}
        e = {**e, **{k: e[k] + msg[k] for k in msg}}
    return m.decoder(v["liquid"])


def test_forward_is_the_message_passing_by_hand():
    """Three blocks (mesh, object and liquid updates in the first, object and liquid in the second, liquid only in
    the last), normalizers with statistics of their own: the model's output is the hand-written message passing."""
    import numpy as np
    import trimesh

    from fluidmanip.geometry import pose
    from fluidmanip.graph.build import SceneMeshes, build_graph

    box = trimesh.creation.box([0.04, 0.04, 0.04])
    meshes = SceneMeshes.from_arrays([(box.vertices, box.faces)], [True])
    rng = np.random.default_rng(0)
    x = torch.tensor(rng.uniform([-0.03, -0.03, 0.018], [0.03, 0.03, 0.04], (40, 3)), dtype=torch.float32)
    hist = torch.stack([x + 0.001 * t * torch.tensor([1.0, -0.5, 0.2]) for t in range(6)])
    poses = torch.tensor(np.stack([pose.make_pose([0.001 * t, 0, 0]) for t in range(6)])[:, None], dtype=torch.float32)
    g = build_graph(hist, poses, meshes, 0.009, 0.0144)
    assert all(g.edges[k][0].numel() > 0 for k in ("ll", "ol", "om", "mo"))
    torch.manual_seed(0)
    m = FullModel(latent=8, steps=3, layers=1)
    with torch.no_grad():
        for norm in m.in_norm.values():
            norm.set(torch.randn_like(norm.mean) * 0.01, torch.rand_like(norm.std) * 0.01 + 0.001)
    torch.testing.assert_close(m(g), _forward_by_hand(m, g), atol=1e-5, rtol=1e-5)


def test_normalizer_inputs_are_the_raw_features_behind_each_normalizer():
    import numpy as np
    import trimesh

    from fluidmanip.geometry import pose
    from fluidmanip.graph.build import SceneMeshes, build_graph

    box = trimesh.creation.box([0.04, 0.04, 0.04])
    meshes = SceneMeshes.from_arrays([(box.vertices, box.faces)], [True])
    x = torch.tensor(np.random.default_rng(1).uniform([-0.03, -0.03, 0.018], [0.03, 0.03, 0.04], (30, 3)), dtype=torch.float32)
    poses = torch.tensor(np.stack([pose.make_pose([0.001 * t, 0, 0]) for t in range(6)])[:, None], dtype=torch.float32)
    g = build_graph(x.expand(6, 30, 3).clone(), poses, meshes, 0.009, 0.0144)
    m = FullModel(latent=4, steps=3, layers=1)
    raw = m.normalizer_inputs(g)
    assert set(raw) == set(m.in_norm) == {"liquid", "object", "mesh", "ll", "ol", "om", "mo"}
    for k in ("liquid", "object", "mesh"):
        assert raw[k] is g.nodes[k]
    for k in ("ll", "ol", "om", "mo"):
        assert raw[k] is g.edges[k][2]
