import torch

from fluidmanip.data.windows import EpisodeSet
from fluidmanip.graph.build import batch_graphs
from fluidmanip.models.registry import MODELS, build_model
from fluidmanip.simulator import GraphSettings, make_graph


def graphs(tiny_dataset, settings):
    eps = EpisodeSet([tiny_dataset])
    return [make_graph(settings, w.positions[:-1], w.poses, w.meshes) for w in (eps.window(0, 10), eps.window(1, 20))]


def test_split_first_layer_matches_concatenation(tiny_dataset):
    s = GraphSettings(0.009, 0.0144)
    g = batch_graphs(graphs(tiny_dataset, s))
    torch.manual_seed(0)
    a = build_model("full", latent=32, steps=2)
    b = build_model("full", latent=32, steps=2, split_first_layer=False)
    b.load_state_dict(a.state_dict())
    torch.testing.assert_close(a(g), b(g), atol=1e-5, rtol=1e-5)


def test_gather_code_paths_agree_in_value_and_gradient(tiny_dataset, monkeypatch):
    """``index_select`` gathers (today's) and ``x[idx]`` gathers (the benchmark's before row) are the same map."""
    from fluidmanip.models import mlp

    g = batch_graphs(graphs(tiny_dataset, GraphSettings(0.009, 0.0144)))
    torch.manual_seed(0)
    model = build_model("full", latent=16, steps=3)
    results = []
    for how in ("select", "index"):
        monkeypatch.setattr(mlp.EdgeMLP, "gather", how)
        model.zero_grad()
        out = model(g)
        out.square().sum().backward()
        results.append((out.detach(), [p.grad.clone() for p in model.parameters()]))
    torch.testing.assert_close(results[0][0], results[1][0])
    for a, b in zip(results[0][1], results[1][1]):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)


def test_batch_predictions_equal_separate_predictions(tiny_dataset):
    s = GraphSettings(0.009, 0.0144)
    gs = graphs(tiny_dataset, s)
    model = build_model("full", latent=32, steps=2)
    together = model(batch_graphs(gs))
    apart = torch.cat([model(g) for g in gs])
    torch.testing.assert_close(together, apart, atol=1e-5, rtol=1e-5)


def test_ablated_has_no_mesh_or_object_update_parameters(tiny_dataset):
    full = build_model("full", latent=16, steps=3)
    ablated = build_model("ablated", latent=16, steps=3)
    names = {n.split(".")[0] + "." + n.split(".")[2] for n, _ in ablated.named_parameters() if n.startswith("blocks")}
    assert names == {"blocks.ll", "blocks.ol", "blocks.liquid"}
    assert sum(p.numel() for p in ablated.parameters()) < sum(p.numel() for p in full.parameters())
    g = graphs(tiny_dataset, GraphSettings(0.009, 0.0144, mesh_nodes=False))[0]
    assert ablated(g).shape == (g.num_liquid, 3)
    assert set(MODELS) >= {"full", "ablated"}


def test_linear_skip_adds_a_linear_map_of_node_and_contact_features(tiny_dataset):
    """Zero at initialization (the model equals one without the skip); set by hand, the output moves by exactly
    the mapped normalized node features plus the summed normalized liquid-object features of each particle."""
    g = batch_graphs(graphs(tiny_dataset, GraphSettings(0.009, 0.0144)))
    torch.manual_seed(0)
    plain = build_model("full", latent=16, steps=2)
    skip = build_model("full", latent=16, steps=2, linear_skip=True)
    skip.load_state_dict(plain.state_dict(), strict=False)
    torch.testing.assert_close(skip(g), plain(g))
    with torch.no_grad():
        skip.skip["liquid"].weight[:, :3] = torch.eye(3)
        skip.skip["ol"].weight[:, :3] = 2.0 * torch.eye(3)
    x_l = skip.in_norm["liquid"](g.nodes["liquid"])[:, :3]
    recv, _, f = g.edges["ol"]
    assert recv.numel() > 0
    x_o = torch.zeros_like(x_l).index_add_(0, recv, 2.0 * skip.in_norm["ol"](f)[:, :3])
    torch.testing.assert_close(skip(g) - plain(g), x_l + x_o, atol=1e-5, rtol=1e-5)
    skip(g).square().sum().backward()
    assert float(skip.skip["ol"].weight.grad.abs().sum()) > 0
