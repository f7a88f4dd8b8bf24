"""Frame-independent mesh preparation for the renderer, cached per :class:`RenderObject`.

Each object's mesh is welded into an indexed mesh (a triangle soup's shared edges then cancel in
the outline paths of :mod:`fluidmanip.viz.painter`), cleared of zero-area faces, given unit face
normals and feature edges (sharp, boundary and non-manifold edges, drawn as lines), and refined
once so that its triangles are small enough for the painter's depth sort: conforming midpoint
splits of long edges, within a face budget of ``max(4 F, F + 4096)``. Floors are not refined.
"""

from __future__ import annotations

import math
import weakref

import numpy as np
from matplotlib.colors import to_rgba

from fluidmanip.viz.objects import RenderObject

_FEATURE_ANGLE_DEG = 35.0


def _merge_vertices(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weld coincident vertices (a triangle soup becomes an indexed mesh, so shared edges cancel)."""
    scale = max(float(np.ptp(vertices, axis=0).max()), 1e-9)
    q = np.round(vertices / (scale * 1e-9)).astype(np.int64)
    _, first, inv = np.unique(q, axis=0, return_index=True, return_inverse=True)
    return vertices[first], inv.reshape(-1)[faces]


def _feature_edges(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, angle_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Sharp (dihedral > ``angle_deg``), boundary and non-manifold edges of a mesh with unit face
    ``normals``: ``(edges [E, 2] vertex ids, adjacent faces [E, 2])`` (a boundary edge repeats its face)."""
    if len(faces) == 0:
        return np.zeros((0, 2), np.int64), np.zeros((0, 2), np.int64)
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    forward = directed[:, 0] < directed[:, 1]
    e = np.sort(directed, axis=1)
    f_of = np.tile(np.arange(len(faces)), 3)
    key = e[:, 0] * (len(vertices) + 1) + e[:, 1]
    order = np.argsort(key, kind="stable")
    _, start, count = np.unique(key[order], return_index=True, return_counts=True)
    second = order[np.minimum(start + 1, len(order) - 1)]
    f1 = f_of[order[start]]
    f2 = np.where(count >= 2, f_of[second], f1)
    # faces wound inconsistently traverse their shared edge the same way: compare with one flipped
    sign = np.where(forward[order[start]] == forward[second], -1.0, 1.0)
    sharp = sign * np.sum(normals[f1] * normals[f2], axis=1) < math.cos(math.radians(angle_deg))
    keep = (count != 2) | sharp
    return e[order[start[keep]]], np.stack([f1[keep], f2[keep]], axis=1)


def _roll_faces(f: np.ndarray, m: np.ndarray, shift: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    idx = (np.arange(3)[None, :] + shift[:, None]) % 3
    return np.take_along_axis(f, idx, axis=1), np.take_along_axis(m, idx, axis=1)


def _refine_mesh(vertices: np.ndarray, faces: np.ndarray, max_edge: float, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Conforming refinement: split edges longer than ``max_edge`` at their midpoints (each face
    becomes 2, 3 or 4 faces with the same orientation) until none is left or ``max_faces`` is hit.

    Elongated triangles (the sides of a thin stick) otherwise break the painter's sort by depth.
    """
    v, f = vertices, faces
    for _ in range(16):
        n_faces, nv = len(f), len(v)
        es = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)  # edge j of face i: row j*F+i
        _, first, inv = np.unique(es[:, 0] * nv + es[:, 1], return_index=True, return_inverse=True)
        ue = es[first]
        length = np.linalg.norm(v[ue[:, 1]] - v[ue[:, 0]], axis=1)
        split = length > max_edge
        n_split = int(split.sum())
        if n_split == 0:
            break
        room = max_faces - n_faces
        if 2 * n_split > room:  # a split edge adds at most one face on either side
            if room < 2:
                break
            cand = np.nonzero(split)[0]
            cand = cand[np.argsort(-length[cand], kind="stable")[: room // 2]]
            split = np.zeros_like(split)
            split[cand] = True
        sidx = np.nonzero(split)[0]
        mid_id = np.full(len(ue), -1, dtype=np.int64)
        mid_id[sidx] = nv + np.arange(len(sidx))
        v = np.concatenate([v, 0.5 * (v[ue[sidx, 0]] + v[ue[sidx, 1]])])
        m = mid_id[inv.reshape(-1)].reshape(3, n_faces).T  # [F, 3]: midpoint of edge j (f_j -> f_j+1) or -1
        cnt = (m >= 0).sum(1)
        new = [f[cnt == 0]]
        s = cnt == 1
        if s.any():  # split edge first
            a, b = _roll_faces(f[s], m[s], np.argmax(m[s] >= 0, axis=1))
            new += [np.stack([a[:, 0], b[:, 0], a[:, 2]], 1), np.stack([b[:, 0], a[:, 1], a[:, 2]], 1)]
        s = cnt == 2
        if s.any():  # unsplit edge last
            a, b = _roll_faces(f[s], m[s], (np.argmin(m[s] >= 0, axis=1) + 1) % 3)
            new += [np.stack([b[:, 0], a[:, 1], b[:, 1]], 1), np.stack([a[:, 0], b[:, 0], b[:, 1]], 1),
                    np.stack([a[:, 0], b[:, 1], a[:, 2]], 1)]
        s = cnt == 3
        if s.any():
            a, b = f[s], m[s]
            new += [np.stack([a[:, 0], b[:, 0], b[:, 2]], 1), np.stack([b[:, 0], a[:, 1], b[:, 1]], 1),
                    np.stack([b[:, 2], b[:, 1], a[:, 2]], 1), np.stack([b[:, 0], b[:, 1], b[:, 2]], 1)]
        f = np.concatenate(new)
    return v, f


def _face_normals(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]) if len(f) else np.zeros((0, 3))
    norm = np.linalg.norm(n, axis=1)
    return n / np.maximum(norm, 1e-300)[:, None], norm


def _refine_to_budget(v: np.ndarray, f: np.ndarray, size: float, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Refine to edges of ``size / 10``, or the shortest length (in steps of 1.35x) whose refinement
    stays within ``max_faces``, so the whole mesh gets the same treatment."""
    target = size / 10.0
    for _ in range(12):
        rv, rf = _refine_mesh(v, f, target, 4 * max_faces)  # capped: just bounds the work
        if len(rf) <= max_faces:
            return rv, rf
        target *= 1.35
    return v, f


class _ObjectCache:
    """Frame-independent data of one object: a welded, refined, indexed body-frame mesh with unit
    face normals, and the feature edges of the (unrefined) welded mesh."""

    def __init__(self, obj: RenderObject) -> None:
        v, f = _merge_vertices(obj.vertices, obj.faces) if len(obj.faces) else (obj.vertices, obj.faces)
        size = float(np.linalg.norm(np.ptp(obj.vertices, axis=0)))
        n, area2 = _face_normals(v, f)
        good = area2 > 1e-14 * max(size, 1e-9) ** 2
        f, n = f[good], n[good]
        self.edges, self.edge_faces = _feature_edges(v, f, n, _FEATURE_ANGLE_DEG)
        self.edge_vertices = v  # the edges index these
        self.edge_normals = n  # and their faces these
        if not obj.is_floor and len(f):
            v, f = _refine_to_budget(v, f, size, max(4 * len(f), len(f) + 4096))
            n, _ = _face_normals(v, f)
        self.vertices, self.faces, self.normals = v, f, n
        rgba = np.array(to_rgba(obj.color))
        self.rgb = rgba[:3]
        self.edge_rgba = np.append(0.55 * rgba[:3], min(1.0, 0.9 * obj.opacity + 0.25))
        self.box = (obj.vertices.min(0), obj.vertices.max(0))


_OBJECT_CACHE: "weakref.WeakKeyDictionary[RenderObject, _ObjectCache]" = weakref.WeakKeyDictionary()


def object_cache(obj: RenderObject) -> _ObjectCache:
    cache = _OBJECT_CACHE.get(obj)
    if cache is None:
        cache = _OBJECT_CACHE[obj] = _ObjectCache(obj)
    return cache
