"""Trajectory metrics. Distances are in metres.

Chamfer distance between point sets A and B (the paper's metric), symmetric:
``CD(A, B) = 1/2 * (mean_{a in A} min_{b in B} |a - b| + mean_{b in B} min_{a in A} |a - b|)``
(Euclidean distances, not squared). A trajectory's score is the mean of the per-frame values.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def chamfer(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Chamfer distance between ``[N, 3]`` and ``[M, 3]`` point sets (see module doc)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if len(a) == 0 or len(b) == 0:
        return float("nan")
    dab, _ = cKDTree(b).query(a, k=1)
    dba, _ = cKDTree(a).query(b, k=1)
    return 0.5 * (float(dab.mean()) + float(dba.mean()))


def chamfer_curve(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Per-frame Chamfer distances ``[T]`` of trajectories ``[T, N, 3]``."""
    return np.array([chamfer(p, t) for p, t in zip(pred, true)])


def position_mse(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Per-frame mean squared particle position error ``[T]`` (m^2), particle i against particle i."""
    return np.mean(np.sum((np.asarray(pred, np.float64) - np.asarray(true, np.float64)) ** 2, -1), -1)


def inside_solids(positions: np.ndarray, poses: np.ndarray, bodies: list, planes: list[bool]) -> tuple[np.ndarray, np.ndarray]:
    """Per frame and particle ``([T, N], [T, N])`` bools: inside a mesh solid (signed distance < 0), below a floor plane.

    ``bodies[k]`` is a :class:`fluidmanip.geometry.query.BodyMesh` (ignored where ``planes[k]``).
    """
    from fluidmanip.geometry import pose
    from fluidmanip.geometry.query import closest_points

    walls = np.zeros(positions.shape[:2], dtype=bool)
    floors = np.zeros(positions.shape[:2], dtype=bool)
    for t, x in enumerate(positions):
        for k, body in enumerate(bodies):
            if planes[k]:
                floors[t] |= pose.apply_inverse(poses[t, k], x)[:, 2] < 0.0
            else:
                walls[t] |= closest_points(body, poses[t, k], x, max_dist=0.05).signed_distance < 0.0
    return walls, floors


def leak_fraction(positions: np.ndarray, poses: np.ndarray, bodies: list, planes: list[bool]) -> np.ndarray:
    """Per-frame fraction ``[T]`` of particles inside any solid (signed distance < 0; below a floor plane)."""
    walls, floors = inside_solids(positions, poses, bodies, planes)
    return (walls | floors).mean(1)


def crossed_between(x0: np.ndarray, x1: np.ndarray, poses0: np.ndarray, poses1: np.ndarray, bodies: list) -> np.ndarray:
    """``[T, N]`` bools: the path of particle i from ``x0[t, i]`` (with objects at ``poses0[t]``) to ``x1[t, i]``
    (objects at ``poses1[t]``), taken relative to each object, crosses that object's surface.

    ``bodies[k]`` is a :class:`fluidmanip.geometry.query.BodyMesh`, or ``None`` to skip object k (floor planes).
    """
    import torch

    from fluidmanip.geometry.query import crossing_faces

    out = np.zeros(np.shape(x0)[:2], dtype=bool)
    for t in range(len(x0)):
        a, b = torch.as_tensor(np.asarray(x0[t])), torch.as_tensor(np.asarray(x1[t]))
        for k, body in enumerate(bodies):
            if body is not None:
                out[t] |= crossing_faces(body, poses0[t, k], poses1[t, k], a, b).numpy() >= 0
    return out


def crossed_walls(positions: np.ndarray, poses: np.ndarray, bodies: list) -> np.ndarray:
    """Per step and particle ``[T - 1, N]`` bools: the particle's path relative to some object (old position in
    the old body frame to new position in the new one) crosses that object's surface: tunnelling through walls."""
    if len(positions) < 2:
        return np.zeros((0, np.shape(positions)[1]), dtype=bool)
    return crossed_between(positions[:-1], positions[1:], poses[:-1], poses[1:], bodies)


def crossing_fraction(positions: np.ndarray, poses: np.ndarray, bodies: list) -> np.ndarray:
    """Per step ``[T - 1]``: the fraction of particles that cross a wall in that step (see :func:`crossed_walls`)."""
    return crossed_walls(positions, poses, bodies).mean(1)


def poured_fraction(positions: np.ndarray, poses: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Per-frame share ``[T]`` of the liquid outside a container's body-frame bounding box.

    ``positions`` ``[T, N, 3]`` world; ``poses`` ``[T, 7]`` the container's poses; ``vertices`` ``[V, 3]`` its
    body-frame vertices. For a jug this is the share poured out.
    """
    from fluidmanip.geometry import pose

    lo, hi = np.min(vertices, 0), np.max(vertices, 0)
    out = np.empty(len(positions))
    for t, x in enumerate(positions):
        local = pose.apply_inverse(poses[t], np.asarray(x, np.float64))
        out[t] = 1.0 - np.all((local > lo) & (local < hi), axis=1).mean()
    return out


def motion_in_container(positions: np.ndarray, poses: np.ndarray, vertices: np.ndarray, frame: int) -> float:
    """RMS displacement (m per frame) in the container's body frame, from ``frame - 1`` to ``frame``, of the
    particles inside its body-frame bounding box at ``frame``: how fast the liquid moves relative to its walls
    (nan where none is inside). Liquid carried rigidly with the container scores 0.

    ``positions`` ``[T, N, 3]`` world; ``poses`` ``[T, 7]`` the container's poses; ``vertices`` ``[V, 3]`` body frame.
    """
    from fluidmanip.geometry import pose

    if not 1 <= frame < len(positions):
        raise ValueError(f"frame must be in 1..{len(positions) - 1}, got {frame}")
    lo, hi = np.min(vertices, 0), np.max(vertices, 0)
    now = pose.apply_inverse(poses[frame], np.asarray(positions[frame], np.float64))
    before = pose.apply_inverse(poses[frame - 1], np.asarray(positions[frame - 1], np.float64))
    inside = np.all((now > lo) & (now < hi), axis=1)
    if not inside.any():
        return float("nan")
    return float(np.sqrt(np.mean(np.sum((now - before)[inside] ** 2, axis=1))))


def neighbour_density(positions: np.ndarray, radius: float) -> np.ndarray:
    """Per-frame mean number ``[T]`` of other particles within ``radius`` (m) of each particle: the liquid's
    compression seen without a kernel (12 at 1.5 spacings in a resting lattice-like liquid)."""
    out = np.empty(len(positions))
    for t, x in enumerate(positions):
        tree = cKDTree(np.asarray(x, np.float64))
        out[t] = (tree.query_ball_point(x, radius, return_length=True) - 1).mean()
    return out
