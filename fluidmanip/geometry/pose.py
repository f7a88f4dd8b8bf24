"""Rigid 6-DOF poses.

Convention (used everywhere in fluidmanip, files included):

* A pose is a float array ``[..., 7]`` = ``[px, py, pz, qx, qy, qz, qw]``: a position in metres
  followed by a unit quaternion in scalar-last order (the layout of ``warp.transform``).
* The quaternion is a Hamilton quaternion that rotates body-frame vectors into the world frame:
  ``x_world = R(q) @ x_body + p``.
* Composition ``compose(a, b)`` is the pose of ``b`` expressed through ``a``:
  ``apply(compose(a, b), x) == apply(a, apply(b, x))``.
* Angular velocities are world-frame vectors in rad/s.

All functions broadcast over leading dimensions and work on numpy arrays. Matrix conversions are
scipy's ``Rotation`` (the same scalar-last order); the functions that build the catalog's motions are
written out here so generated poses stay bit for bit what they were, and are tested against scipy.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

IDENTITY = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[..., 4]`` with a non-negative scalar part (a canonical sign)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0.0, -q, q)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of ``[..., 4]`` scalar-last quaternions."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion)."""
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def quat_from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation by ``angle`` (rad) about ``axis`` (``[..., 3]``, any length > 0)."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle, dtype=np.float64)[..., None]
    return np.concatenate([axis * np.sin(half), np.cos(half)], axis=-1)


def quat_from_rotvec(rotvec: np.ndarray) -> np.ndarray:
    """Quaternion from a rotation vector ``[..., 3]`` (axis times angle, rad); zero maps to identity."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(a/2)/a -> 1/2 as a -> 0; the series keeps small rotations exact to float precision.
    safe = np.where(angle > 1e-8, angle, 1.0)
    scale = np.where(angle > 1e-8, np.sin(half) / safe, 0.5 - angle**2 / 48.0)
    return np.concatenate([rotvec * scale, np.cos(half)], axis=-1)


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector ``[..., 3]`` (angle in [0, pi]) of a unit quaternion."""
    q = quat_normalize(q)
    s = np.linalg.norm(q[..., :3], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., 3:4])
    safe = np.where(s > 1e-12, s, 1.0)
    scale = np.where(s > 1e-12, angle / safe, 2.0)
    return q[..., :3] * scale


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix ``[..., 3, 3]`` of a unit quaternion ``[..., 4]``."""
    q = np.asarray(q, dtype=np.float64)
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(q.shape[:-1] + (3, 3))


def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[..., 4]`` (non-negative scalar part) of a rotation matrix ``[..., 3, 3]``."""
    m = np.asarray(m, dtype=np.float64)
    return quat_normalize(Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat().reshape(m.shape[:-2] + (4,)))


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` ``[..., 3]`` by unit quaternions ``q`` ``[..., 4]`` (broadcasting)."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u = q[..., :3]
    w = q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def make_pose(position=(0.0, 0.0, 0.0), quat=(0.0, 0.0, 0.0, 1.0)) -> np.ndarray:
    """Pose ``[7]`` from a position ``[3]`` and a quaternion ``[4]`` (normalized here)."""
    return np.concatenate([np.asarray(position, dtype=np.float64), quat_normalize(quat)], axis=-1)


def apply(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Body-frame points ``[..., 3]`` to world frame under ``pose`` ``[..., 7]``."""
    pose = np.asarray(pose, dtype=np.float64)
    return quat_rotate(pose[..., 3:], points) + pose[..., :3]


def apply_inverse(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """World-frame points ``[..., 3]`` to the body frame of ``pose`` ``[..., 7]``."""
    pose = np.asarray(pose, dtype=np.float64)
    return quat_rotate(quat_conj(pose[..., 3:]), np.asarray(points, dtype=np.float64) - pose[..., :3])


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose ``a ∘ b``: first ``b``, then ``a``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    p = quat_rotate(a[..., 3:], b[..., :3]) + a[..., :3]
    q = quat_normalize(quat_mul(a[..., 3:], b[..., 3:]))
    return np.concatenate([p, q], axis=-1)


def inverse(pose: np.ndarray) -> np.ndarray:
    """Inverse pose: ``compose(inverse(a), a) == identity``."""
    pose = np.asarray(pose, dtype=np.float64)
    qi = quat_conj(pose[..., 3:])
    return np.concatenate([-quat_rotate(qi, pose[..., :3]), quat_normalize(qi)], axis=-1)


def slerp(q0: np.ndarray, q1: np.ndarray, t) -> np.ndarray:
    """Spherical interpolation of unit quaternions along the shorter arc; ``t`` in [0, 1]."""
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    small = sin_theta < 1e-8
    safe = np.where(small, 1.0, sin_theta)
    w0 = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    w1 = np.where(small, t, np.sin(t * theta) / safe)
    return quat_normalize(w0 * q0 + w1 * q1)


def interpolate(a: np.ndarray, b: np.ndarray, t) -> np.ndarray:
    """Pose between ``a`` (t=0) and ``b`` (t=1): linear in position, slerp in rotation."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    tt = np.asarray(t, dtype=np.float64)[..., None]
    return np.concatenate([(1.0 - tt) * a[..., :3] + tt * b[..., :3], slerp(a[..., 3:], b[..., 3:], t)], axis=-1)


def velocities(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Linear and angular velocity of a body moving from pose ``a`` to ``b`` in ``dt`` seconds.

    Returns ``(v [..., 3], w [..., 3])``: the finite-difference velocity of the body origin (m/s)
    and the world-frame angular velocity (rad/s) of the constant-rate rotation ``q_b q_a^-1``.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    v = (b[..., :3] - a[..., :3]) / dt
    dq = quat_mul(b[..., 3:], quat_conj(a[..., 3:]))
    w = quat_to_rotvec(dq) / dt
    return v, w


def integrate(pose: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """Pose after moving with constant linear ``v`` and world angular ``w`` for ``dt``; inverse of :func:`velocities`."""
    pose = np.asarray(pose, dtype=np.float64)
    p = pose[..., :3] + np.asarray(v) * dt
    q = quat_normalize(quat_mul(quat_from_rotvec(np.asarray(w) * dt), pose[..., 3:]))
    return np.concatenate([p, q], axis=-1)


def point_velocity(v: np.ndarray, w: np.ndarray, origin: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Velocity ``v + w x (x - origin)`` of world points ``[..., 3]`` rigidly attached to a body."""
    return np.asarray(v) + np.cross(np.asarray(w), np.asarray(points) - np.asarray(origin))
