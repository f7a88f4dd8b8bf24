"""Boundary particles: points on the objects' surfaces, for datasets that see walls as particles.

LagrangeBench and DeepMind's GNS represent walls as particles of a non-fluid type whose positions
are given at every step. :func:`sample_mesh` covers a body-frame mesh with points no closer than
``0.75 spacing`` to each other (greedy Poisson-disk thinning of a dense random sample: a maximal
packing at that radius holds about one point per ``spacing^2`` of area, as a square lattice of
pitch ``spacing`` does, whatever the triangulation); :func:`sample_plane` lays a square
lattice of ``spacing`` on a floor's top face (``z_b = 0``) over a given body-frame rectangle,
since a floor is an infinite half-space to the ground truth and only the part near the liquid
matters.

All points are body-frame, metres, ``[M, 3]`` float64; the exporter places them per frame with
the object's pose. Sampling is deterministic for a given ``seed``.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

# Candidates per spacing^2 of area: enough that the greedy thinning leaves no hole much above its radius.
_OVERSAMPLE = 8
# Thinning radius in spacings: a maximal random packing at radius r holds ~0.58 / r^2 points per
# unit area (measured on boxes and the vase), so 0.75 gives the ~1 / spacing^2 of a lattice.
THIN_RADIUS = 0.75


def sample_mesh(vertices: np.ndarray, faces: np.ndarray, spacing: float, seed: int = 0) -> np.ndarray:
    """Points ``[M, 3]`` on the surface of a body-frame mesh, pairwise at least ``0.75 spacing`` apart."""
    mesh = trimesh.Trimesh(np.asarray(vertices, np.float64), np.asarray(faces, np.int64), process=False)
    area = float(mesh.area)
    if area <= 0.0:
        return np.zeros((0, 3))
    count = max(int(np.ceil(_OVERSAMPLE * area / spacing**2)), 1)
    candidates, _ = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return poisson_thin(np.asarray(candidates, np.float64), THIN_RADIUS * spacing)


def poisson_thin(points: np.ndarray, radius: float) -> np.ndarray:
    """A maximal subset of ``points`` (kept in order) with no two closer than ``radius``."""
    if len(points) == 0:
        return points.reshape(0, 3)
    neighbours = cKDTree(points).query_ball_point(points, r=radius * (1.0 - 1e-9))
    alive = np.ones(len(points), bool)
    keep = []
    for i, near in enumerate(neighbours):
        if alive[i]:
            keep.append(i)
            alive[near] = False
    return points[np.asarray(keep, np.int64)]


def sample_plane(lo: np.ndarray, hi: np.ndarray, spacing: float) -> np.ndarray:
    """A square lattice ``[M, 3]`` of pitch ``spacing`` on ``z_b = 0`` over the body-frame rectangle
    ``lo[:2]``..``hi[:2]`` (both ends included where they fall on the lattice)."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    if np.any(hi[:2] < lo[:2]):
        return np.zeros((0, 3))
    xs = lo[0] + spacing * np.arange(int(np.floor((hi[0] - lo[0]) / spacing)) + 1)
    ys = lo[1] + spacing * np.arange(int(np.floor((hi[1] - lo[1]) / spacing)) + 1)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)
