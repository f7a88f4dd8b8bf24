"""Graph-building details that the feature tests do not reach: the types of the static scene data, the contact
band's growth by the newest displacement only, and batching graphs whose edge sets join other node sets."""

import numpy as np
import torch
import trimesh

from fluidmanip.geometry import pose
from fluidmanip.graph.build import EDGE_NODES, SceneMeshes, batch_graphs, build_graph

F64 = torch.float64
S = 0.006


def test_scene_meshes_convert_what_scenes_hand_them():
    """Scene objects carry float32 vertices and int32 faces; floors may come as 0 / 1. The meshes hold int64 faces,
    vertices and centres in the requested dtype and boolean flags, with or without ``planes``."""
    box = trimesh.creation.box([0.1, 0.2, 0.3])
    v, f = np.asarray(box.vertices, np.float32), np.asarray(box.faces, np.int32)
    for dtype in (torch.float32, F64):
        m = SceneMeshes.from_arrays([(v, f), (v, f)], [1, 0], dtype=dtype)
        assert m.faces[0].dtype == torch.int64 and m.vertices[1].dtype == dtype and m.com.dtype == dtype
        assert m.kinematic.dtype == torch.bool and m.kinematic.tolist() == [True, False]
        assert m.planes.dtype == torch.bool and m.planes.tolist() == [False, False]
        torch.testing.assert_close(m.faces[1], torch.as_tensor(f, dtype=torch.int64))
        floors = SceneMeshes.from_arrays([(v, f), (v, f)], [False, False], planes=[0, 1], dtype=dtype)
        assert floors.planes.dtype == torch.bool and floors.planes.tolist() == [False, True]
        assert SceneMeshes.from_arrays([], [], dtype=dtype).com.dtype == dtype


def _floor():
    floor = trimesh.creation.box([0.5, 0.5, 0.02])
    floor.apply_translation([0, 0, -0.01])
    return SceneMeshes.from_arrays([(floor.vertices, floor.faces)], [False], dtype=F64)


def test_contact_band_grows_by_the_newest_displacement_only():
    """Particle 0 rests 30 mm above the floor and drops 40 mm in its last step: its band (14.4 mm + 40 mm) reaches
    the floor. Particle 1 fell 40 mm per frame earlier and rests for the last step at the same height: no edge.
    Particle 2 drops 40 mm in the step before the last only: no edge either."""
    z0 = [0.07, 0.07, 0.07, 0.07, 0.07, 0.03]
    z1 = [0.23, 0.19, 0.15, 0.11, 0.07, 0.07]
    z2 = [0.07, 0.07, 0.07, 0.07, 0.03, 0.03]
    x = torch.tensor([[[0.0, 0.0, a], [0.1, 0.0, b], [-0.1, 0.0, c]] for a, b, c in zip(z0, z1, z2)], dtype=F64)
    u = torch.tensor(np.broadcast_to(pose.make_pose([0, 0, 0]), (6, 1, 7)).copy())
    meshes = _floor()
    grown = build_graph(x, u, meshes, 1.5 * S, 2.4 * S, contact_growth=True)
    assert grown.edges["ol"][0].tolist() == [0]
    torch.testing.assert_close(grown.edges["ol"][2][0, :3], torch.tensor([0.0, 0.0, -0.03], dtype=F64))
    assert build_graph(x, u, meshes, 1.5 * S, 2.4 * S).edges["ol"][0].numel() == 0


def test_batching_keeps_the_edge_ends_of_its_graphs():
    """Baseline graphs join their edge sets to other node sets than the paper's graph; a batch of them keeps those
    ends (a model reads the receiver and sender sets from them) and offsets each edge set by its own sets."""
    from fluidmanip.graph.baseline import BASELINE_ENDS, build_baseline_graph

    meshes = _floor()
    u = torch.tensor(np.broadcast_to(pose.make_pose([0, 0, 0]), (6, 1, 7)).copy())
    rng = np.random.default_rng(0)
    gs = [build_baseline_graph(torch.tensor(rng.uniform([-0.02, -0.02, 0.002], [0.02, 0.02, 0.02], (n, 3)))
                               .expand(6, n, 3).clone(), u, meshes, 1.5 * S, 2.4 * S) for n in (20, 30)]
    batched = batch_graphs(gs)
    assert batched.ends == gs[0].ends == {k: BASELINE_ENDS[k] for k in ("ll", "lm", "ml")} != EDGE_NODES  # no mesh edges asked for
    for et, (rset, sset) in batched.ends.items():
        r0, s0, _ = gs[0].edges[et]
        r, s, _ = batched.edges[et]
        n0 = r0.numel()
        assert torch.equal(r[:n0], r0) and torch.equal(s[:n0], s0)
        torch.testing.assert_close(r[n0:], gs[1].edges[et][0] + gs[0].nodes[rset].shape[0])
        torch.testing.assert_close(s[n0:], gs[1].edges[et][1] + gs[0].nodes[sset].shape[0])
