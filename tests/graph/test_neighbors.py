import torch
from scipy.spatial import cKDTree

from fluidmanip.graph.neighbors import radius_pairs


def _as_set(recv, send):
    return set(zip(recv.tolist(), send.tolist()))


def test_self_pairs_match_kdtree(rng):
    x = rng.uniform(0, 0.1, size=(800, 3))
    recv, send = radius_pairs(torch.tensor(x), 0.012)
    ref = cKDTree(x).query_pairs(0.012, output_type="ndarray")
    expected = {(int(a), int(b)) for a, b in ref} | {(int(b), int(a)) for a, b in ref}
    assert _as_set(recv, send) == expected
    assert torch.all(recv[1:] >= recv[:-1])


def test_bipartite_pairs_match_kdtree(rng):
    x = rng.uniform(0, 0.1, size=(300, 3))
    y = rng.uniform(0, 0.1, size=(500, 3))
    recv, send = radius_pairs(torch.tensor(x, dtype=torch.float32), 0.02, torch.tensor(y))
    ref = cKDTree(y).query_ball_point(x, 0.02)
    expected = {(i, j) for i, js in enumerate(ref) for j in js}
    assert _as_set(recv, send) == expected


def test_empty_inputs():
    r, s = radius_pairs(torch.zeros(0, 3), 0.1)
    assert r.numel() == 0 and s.numel() == 0
