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
