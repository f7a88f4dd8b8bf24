"""Angular velocity of a liquid about an axis (the cement-mixer measurement).

For particles at ``x`` with velocities ``v`` and an axis through ``c`` along unit ``a``, the liquid's
angular velocity is the least-squares rigid rotation rate about the axis:
``w = sum (r_perp x v) . a / sum |r_perp|^2`` with ``r_perp`` the particle's offset from the axis.
A liquid turning rigidly at rate w gives exactly w; a liquid at rest gives 0.
"""

from __future__ import annotations

import numpy as np


def angular_velocity_about_axis(x: np.ndarray, v: np.ndarray, center: np.ndarray, axis: np.ndarray) -> float:
    """Rate (rad per unit time of ``v``) of ``[N, 3]`` points ``x`` moving with ``v`` about the axis."""
    a = np.asarray(axis, np.float64)
    a = a / np.linalg.norm(a)
    r = np.asarray(x, np.float64) - np.asarray(center, np.float64)
    r_perp = r - np.outer(r @ a, a)
    den = np.sum(r_perp * r_perp)
    return float(np.sum(np.cross(r_perp, v) @ a) / den) if den > 0 else 0.0


def angular_velocity_curve(positions: np.ndarray, centers: np.ndarray, axes: np.ndarray, dt: float = 1.0) -> np.ndarray:
    """``[T - 1]`` rates from a trajectory ``[T, N, 3]`` (central positions, finite-difference velocities);
    ``centers`` and ``axes`` are ``[T, 3]`` (the axis may move with its body)."""
    x = 0.5 * (positions[1:] + positions[:-1])
    v = (positions[1:] - positions[:-1]) / dt
    c = 0.5 * (centers[1:] + centers[:-1])
    a = 0.5 * (axes[1:] + axes[:-1])
    return np.array([angular_velocity_about_axis(x[t], v[t], c[t], a[t]) for t in range(len(x))])
