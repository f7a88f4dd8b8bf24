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


def leak_fraction(positions: np.ndarray, poses: np.ndarray, bodies: list, planes: list[bool]) -> np.ndarray:
    """Per-frame fraction ``[T]`` of particles inside any solid (signed distance < 0; below a floor plane).

    ``bodies[k]`` is a :class:`fluidmanip.geometry.query.BodyMesh` (ignored where ``planes[k]``).
    """
    from fluidmanip.geometry import pose as P
    from fluidmanip.geometry.query import closest_points

    out = np.zeros(len(positions))
    for t, x in enumerate(positions):
        inside = np.zeros(len(x), dtype=bool)
        for k, body in enumerate(bodies):
            if planes[k]:
                inside |= P.apply_inverse(poses[t, k], x)[:, 2] < 0.0
            else:
                inside |= closest_points(body, poses[t, k], x, max_dist=0.05).signed_distance < 0.0
        out[t] = inside.mean()
    return out


def crossing_fraction(positions: np.ndarray, poses: np.ndarray, bodies: list) -> np.ndarray:
    """Per step ``[T - 1]``: the fraction of particles whose path relative to some object (old position in the
    old body frame to new position in the new one) crosses that object's surface: tunnelling through walls.

    ``bodies[k]`` is a :class:`fluidmanip.geometry.query.BodyMesh`, or ``None`` to skip object k (floor planes).
    """
    import torch

    from fluidmanip.geometry.query import crossing_faces

    out = np.zeros(max(len(positions) - 1, 0))
    for t in range(len(positions) - 1):
        crossed = np.zeros(positions.shape[1], dtype=bool)
        x0, x1 = torch.as_tensor(positions[t]), torch.as_tensor(positions[t + 1])
        for k, body in enumerate(bodies):
            if body is not None:
                crossed |= crossing_faces(body, poses[t, k], poses[t + 1, k], x0, x1).numpy() >= 0
        out[t] = crossed.mean()
    return out
