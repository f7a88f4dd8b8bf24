"""Mesh oversampling for the node-based baselines (GNS, MGN, MGN*).

Those models see a rigid body only through its vertices, so the paper gives them meshes with 2-5x
as many vertices as ours (its Table 3). Splitting edges at their midpoints adds vertices that lie
exactly on the original surface; the shape is unchanged.
"""

from __future__ import annotations

import numpy as np
import trimesh


def oversample(vertices: np.ndarray, faces: np.ndarray, factor: float = 3.0, max_iterations: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices, faces)`` with about ``factor`` times the vertices, every new vertex on the old surface.

    Edges longer than a threshold are split at midpoints (``trimesh.remesh.subdivide_to_size``);
    the threshold is bisected until the vertex count is within 10 % of the target (or the closest).
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    if factor <= 1.0:
        return v, f
    target = factor * len(v)
    edges = np.linalg.norm(v[f[:, [1, 2, 0]]] - v[f], axis=-1)
    lo, hi = edges.max() * 1e-3, edges.max()
    best = (v, f)
    best_err = np.inf
    for _ in range(max_iterations):
        mid = np.sqrt(lo * hi)
        nv, nf = trimesh.remesh.subdivide_to_size(v, f, max_edge=mid, max_iter=20)
        nv, nf = _merge(nv, nf)
        err = abs(len(nv) - target) / target
        if err < best_err:
            best, best_err = (nv, nf), err
        if err < 0.1:
            break
        if len(nv) > target:
            lo = mid
        else:
            hi = mid
    return best


def _merge(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weld duplicate vertices that edge splitting created on shared edges."""
    m = trimesh.Trimesh(v, f, process=False)
    m.merge_vertices()
    return np.asarray(m.vertices), np.asarray(m.faces)


def mesh_edges(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges ``[E, 2]`` of a triangle mesh."""
    f = np.asarray(faces, np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = np.sort(e, axis=1)
    return np.unique(e, axis=0)
