"""Parts of graph building with values worked out by hand: the closest point on the BVH's chosen feature,
the lattice rest density, the static scene data and the batching of graphs with every node set."""

import numpy as np
import pytest
import torch
import trimesh

from fluidmanip.geometry import pose
from fluidmanip.graph.build import SceneMeshes, batch_graphs, build_graph, closest_on_feature, lattice_density

F64 = torch.float64
TRI = torch.tensor([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], dtype=F64)  # a, b, c in the z = 0 plane


@pytest.mark.parametrize("p, uv, expected", [
    ([0.2, 0.2, 0.5], [0.6, 0.2], [0.2, 0.2, 0.0]),  # no weight zero: the face's plane
    ([0.5, -0.3, 0.2], [0.5, 0.5], [0.5, 0.0, 0.0]),  # c's weight zero: edge a-b
    ([0.6, 0.6, 0.3], [0.0, 0.5], [0.5, 0.5, 0.0]),  # a's weight zero: edge b-c
    ([-0.2, 0.4, 0.1], [0.5, 0.0], [0.0, 0.4, 0.0]),  # b's weight zero: edge c-a
    ([1.5, -0.1, 0.2], [0.5, 0.5], [1.0, 0.0, 0.0]),  # edge a-b, beyond b: clamped to b
    ([-0.3, -0.2, 0.1], [1.0, 0.0], [0.0, 0.0, 0.0]),  # two weights zero: vertex a
    ([0.1, 1.3, -0.2], [0.0, 0.0], [0.0, 1.0, 0.0]),  # vertex c
    ([0.5, -0.3, 0.2], [0.5, 0.5 - 5e-6], [0.5, 0.0, 0.0]),  # a weight below the tolerance counts as zero
])
def test_closest_point_on_the_selected_feature(p, uv, expected):
    c = closest_on_feature(torch.tensor([p], dtype=F64), TRI[None], torch.tensor([uv], dtype=F64))
    np.testing.assert_allclose(c.numpy()[0], expected, rtol=0, atol=1e-12)


def test_closest_point_follows_the_triangles_own_plane():
    tri = TRI + torch.tensor([0.0, 0.0, 0.3], dtype=F64)  # lifted to z = 0.3, normal (0, 0, 1) either way
    c = closest_on_feature(torch.tensor([[0.2, 0.2, -0.5]], dtype=F64), tri[None], torch.tensor([[0.6, 0.2]], dtype=F64))
    np.testing.assert_allclose(c.numpy()[0], [0.2, 0.2, 0.3], rtol=0, atol=1e-12)


def test_lattice_density_by_hand():
    # 1.5 spacings: the site itself, 6 face neighbours at 1, 12 edge neighbours at sqrt 2 (corners at sqrt 3 are out).
    r2 = 1.5**2
    assert lattice_density(1.5) == pytest.approx(1 + 6 * (1 - 1 / r2) ** 3 + 12 * (1 - 2 / r2) ** 3, rel=1e-14)
    # 2 spacings: faces, edges and corners in; the site 2 spacings away lies on the sphere (weight 0).
    assert lattice_density(2.0) == pytest.approx(1 + 6 * 0.75**3 + 12 * 0.5**3 + 8 * 0.25**3, rel=1e-14)


def test_scene_meshes_hold_centres_of_mass_types_and_floors():
    box = trimesh.creation.box([0.1, 0.2, 0.3])
    box.apply_translation([0.01, 0.02, 0.03])
    open_box = trimesh.Trimesh(box.vertices, box.faces[2:], process=False)  # two faces gone: not a volume
    lopsided = trimesh.creation.box([0.1, 0.1, 0.1])
    lopsided = trimesh.Trimesh(np.vstack([lopsided.vertices, [[0.05, 0.05, 0.05]]]), lopsided.faces, process=False)
    m = SceneMeshes.from_arrays([(box.vertices, box.faces), (open_box.vertices, open_box.faces),
                                 (lopsided.vertices, lopsided.faces)], [True, False, True], dtype=F64)
    assert m.num_objects == 3 and [len(v) for v in m.vertices] == [8, 8, 9]
    np.testing.assert_allclose(m.com[0].numpy(), [0.01, 0.02, 0.03], atol=1e-12)  # the volume centroid
    np.testing.assert_allclose(m.com[1].numpy(), open_box.vertices.mean(0), atol=1e-12)  # the vertex mean
    np.testing.assert_allclose(m.com[2].numpy(), [0.0, 0.0, 0.0], atol=1e-12)  # an unused vertex does not shift it
    assert m.com.dtype == F64 and m.vertices[0].dtype == F64 and m.faces[0].dtype == torch.int64
    assert m.kinematic.dtype == torch.bool and m.kinematic.tolist() == [True, False, True]
    assert m.planes.tolist() == [False, False, False]
    floors = SceneMeshes.from_arrays([(box.vertices, box.faces)] * 2, [False, True], planes=[True, False])
    assert floors.planes.tolist() == [True, False] and floors.vertices[0].dtype == torch.float32
    empty = SceneMeshes.from_arrays([], [], dtype=F64)
    assert empty.com.shape == (0, 3) and empty.com.dtype == F64 and empty.planes.shape == (0,)


def test_batching_offsets_every_edge_set_by_its_own_node_sets():
    cube = trimesh.creation.box([0.02, 0.02, 0.02])
    m = SceneMeshes.from_arrays([(cube.vertices, cube.faces)] * 2, [True, False], dtype=F64)
    poses = torch.tensor(np.tile(np.stack([pose.make_pose([0, 0, 0]), pose.make_pose([0.1, 0, 0])]), (6, 1, 1)), dtype=F64)
    x = torch.tensor([[0.013, 0.0, 0.0], [0.017, 0.0, 0.0], [0.3, 0.0, 0.0]], dtype=F64).expand(6, 3, 3).clone()
    g1 = build_graph(x, poses, m, 0.005, 0.005)
    g2 = build_graph(x[:, :2], poses, m, 0.005, 0.005)
    b = batch_graphs([g1, g2])
    assert b.sizes == {"liquid": [3, 2], "object": [2, 2], "mesh": [16, 16]}
    for et, (rset, sset) in b.ends.items():
        r, s, f = b.edges[et]
        n1 = g1.edges[et][0].numel()
        assert r.numel() == n1 + g2.edges[et][0].numel() and r.numel() > 0, et
        torch.testing.assert_close(r[n1:], g2.edges[et][0] + g1.nodes[rset].shape[0])
        torch.testing.assert_close(s[n1:], g2.edges[et][1] + g1.nodes[sset].shape[0])
        torch.testing.assert_close(f[n1:], g2.edges[et][2])
    for k in ("liquid", "object", "mesh"):
        torch.testing.assert_close(b.nodes[k], torch.cat([g1.nodes[k], g2.nodes[k]]))
    assert batch_graphs([g1]) is g1


def test_an_object_without_contacts_leaves_later_objects_and_empty_edges_keep_their_width():
    box = trimesh.creation.box([0.1, 0.1, 0.1])
    m = SceneMeshes.from_arrays([(box.vertices, box.faces)] * 2, [False, True], dtype=F64)
    poses = torch.tensor(np.tile(np.stack([pose.make_pose([1.0, 0, 0]), pose.make_pose([0, 0, 0])]), (6, 1, 1)), dtype=F64)
    x = torch.tensor([[0.053, 0.01, 0.02]], dtype=F64).expand(6, 1, 3).clone()
    r, s, f = build_graph(x, poses, m, 0.005, 0.005).edges["ol"]
    assert r.tolist() == [0] and s.tolist() == [1]  # the far first object has no contact; the second still does
    far = x + 0.5
    for kw, width in [({}, 8), ({"surface_velocity": True}, 11), ({"signed_walls": True}, 9),
                      ({"surface_velocity": True, "signed_walls": True}, 12), ({"invariant": True}, 11)]:
        assert build_graph(far, poses, m, 0.005, 0.005, **kw).edges["ol"][2].shape == (0, width), kw


def test_every_face_can_be_the_closest_one():
    """Face 0 included: a particle 3 mm in front of the centre of each face meets the surface there."""
    box = trimesh.creation.box([0.1, 0.1, 0.1])
    m = SceneMeshes.from_arrays([(box.vertices, box.faces)], [True], dtype=F64)
    centres = box.triangles_center + 0.003 * box.face_normals
    x = torch.tensor(centres, dtype=F64).expand(6, len(centres), 3).clone()
    poses = torch.tensor(np.tile(pose.IDENTITY, (6, 1, 1)), dtype=F64)
    r, _, f = build_graph(x, poses, m, 1e-4, 0.005).edges["ol"]
    assert sorted(r.tolist()) == list(range(len(centres)))
    np.testing.assert_allclose(f[:, 6].numpy(), 0.003, atol=1e-12)


def test_edge_points_are_clamped_at_both_ends():
    c = closest_on_feature(torch.tensor([[-0.5, -0.1, 0.0]], dtype=F64), TRI[None], torch.tensor([[0.5, 0.5]], dtype=F64))
    np.testing.assert_allclose(c.numpy()[0], [0.0, 0.0, 0.0], atol=1e-12)  # before a on edge a-b: a


def test_batching_three_graphs_offsets_by_all_earlier_ones():
    cube = trimesh.creation.box([0.02, 0.02, 0.02])
    m = SceneMeshes.from_arrays([(cube.vertices, cube.faces)], [True], dtype=F64)
    poses = torch.tensor(np.tile(pose.IDENTITY, (6, 1, 1)), dtype=F64)
    graphs = [build_graph(torch.tensor([[0.013 + 0.001 * i, 0, 0], [0.017, 0, 0]], dtype=F64).expand(6, 2, 3).clone(),
                          poses, m, 0.005, 0.005) for i in range(3)]
    b = batch_graphs(graphs)
    r, s, _ = b.edges["ol"]
    n = [g.edges["ol"][0].numel() for g in graphs]
    torch.testing.assert_close(r[n[0] + n[1]:], graphs[2].edges["ol"][0] + 4)
    torch.testing.assert_close(s[n[0] + n[1]:], graphs[2].edges["ol"][1] + 2)
    assert b.sizes["liquid"] == [2, 2, 2]


def test_a_scene_without_objects_has_empty_object_sets_of_the_right_shapes():
    m = SceneMeshes.from_arrays([], [], dtype=F64)
    x = torch.tensor([[0.0, 0.0, 0.0], [0.004, 0.0, 0.0]], dtype=F64).expand(6, 2, 3).clone()
    g = build_graph(x, torch.zeros((6, 0, 7), dtype=F64), m, 0.005, 0.005)
    assert g.nodes["object"].shape == (0, 32) and g.nodes["mesh"].shape == (0, 17) and g.nodes["liquid"].shape == (2, 15)
    assert g.edges["ol"][2].shape == (0, 8) and g.edges["om"][2].shape == (0, 4) and g.edges["mo"][2].shape == (0, 4)
    assert g.edges["ll"][2].shape == (2, 4)
    for k in ("object", "mesh"):
        assert g.nodes[k].dtype == F64, k
    for et in ("ol", "om", "mo"):
        assert g.edges[et][2].dtype == F64 and g.edges[et][0].dtype == torch.int64 and g.edges[et][1].dtype == torch.int64, et
