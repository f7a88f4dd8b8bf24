"""GNS / MGN / MGN*: graph sizes by hand, oversampling keeps the surface, each trains and rolls out."""

import numpy as np
import pytest
import torch
import trimesh

from fluidmanip.geometry import pose
from fluidmanip.geometry.oversample import mesh_edges, oversample
from fluidmanip.graph.baseline import build_baseline_graph
from fluidmanip.graph.build import SceneMeshes
from fluidmanip import checkpoint
from fluidmanip.training.train_config import TrainConfig
from fluidmanip.training.train import train


@pytest.mark.slow
def test_oversampling_keeps_the_surface():
    from fluidmanip.geometry.mesh_catalog import get_mesh

    m = get_mesh("beaker")
    v, f = oversample(m.vertices, m.faces, 3.0)
    assert 2.0 <= len(v) / len(m.vertices) <= 5.0
    _, dist, _ = trimesh.proximity.closest_point(m, v)
    assert dist.max() < 1e-7
    assert trimesh.Trimesh(v, f).is_watertight
    assert abs(trimesh.Trimesh(v, f).volume - m.volume) < 1e-9


def test_baseline_graph_matches_a_hand_count():
    box = trimesh.creation.box([0.1, 0.1, 0.1])  # 8 vertices, 18 undirected edges; corner (0.05, 0.05, 0.05)
    floor = trimesh.creation.box([1, 1, 0.02])
    meshes = SceneMeshes.from_arrays([(box.vertices, box.faces), (floor.vertices, floor.faces)], [True, False],
                                     dtype=torch.float64, planes=[False, True])
    pts = torch.tensor([[0.056, 0.05, 0.05], [0.061, 0.05, 0.05], [0.3, 0, 0.2]], dtype=torch.float64)
    poses = np.tile(pose.IDENTITY, (6, 2, 1))
    poses[:, 0, 2] = 0.2  # the box hangs 20 cm above the floor plane at z = 0
    for t in range(6):
        poses[t, 0, 0] = 0.001 * t
    positions = (pts + torch.tensor([0.005, 0, 0.2], dtype=torch.float64)).expand(6, 3, 3).clone()
    g = build_baseline_graph(positions, torch.tensor(poses), meshes, 0.0055, 0.012, mesh_edges_on=True)
    assert g.nodes["liquid"].shape == (3, 49) and g.nodes["mesh"].shape == (8, 49)  # floor vertices are not nodes
    assert sorted(zip(*[t.tolist() for t in g.edges["ll"][:2]])) == [(0, 1), (1, 0)]
    # The box corner (x = 0.055 at t + 1) is within 12 mm of particles 0 (1 mm) and 1 (6 mm) only.
    assert sorted(g.edges["lm"][0].tolist()) == [0, 1] and g.edges["ml"][0].numel() == 2
    assert g.edges["mm"][0].numel() == 2 * len(mesh_edges(box.faces)) == 36
    # Control features: the box moves 1 mm per frame along x, on every node.
    np.testing.assert_allclose(g.nodes["liquid"][0, 18:21].numpy(), [0.001, 0, 0], atol=1e-12)
    np.testing.assert_allclose(g.nodes["mesh"][:, 18].numpy(), 0.001, atol=1e-12)
    # Floor distance (clipped at r_object) and node types.
    np.testing.assert_allclose(g.nodes["liquid"][:, -1].numpy(), 0.012)
    assert g.nodes["liquid"][:, 15].tolist() == [1, 1, 1] and g.nodes["mesh"][:, 16].tolist() == [1] * 8


@pytest.mark.slow
@pytest.mark.parametrize("model", ["gns", "mgn", "mgn_star"])
def test_baseline_trains_and_rolls_out(model, tiny_dataset, tmp_path):
    cfg = TrainConfig(train=(str(tiny_dataset),), out=str(tmp_path / model), model=model, latent=16, processor_steps=2,
                      steps=3, batch_size=2, stats_samples=4, valid_every=0)
    result = train(cfg, progress=False)
    ck = checkpoint.load(result.checkpoint)
    assert ck["graph"]["kind"] == "baseline" and ck["graph"]["oversample"] == 3.0
    from fluidmanip.rollout import rollout_file
    import h5py

    sim, _ = checkpoint.simulator_from_checkpoint(result.checkpoint)
    out = rollout_file(sim, tiny_dataset, tmp_path / f"{model}.h5", episodes=[0], frames=10, progress=False)
    with h5py.File(out) as f:
        pred = f["episodes"]["00000"]["predicted"][()]
    assert pred.shape[0] == 10 and np.isfinite(pred).all()
