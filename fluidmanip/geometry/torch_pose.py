"""Differentiable pose maths in torch, same convention as :mod:`fluidmanip.geometry.pose`.

Poses are ``[..., 7]`` = ``[px, py, pz, qx, qy, qz, qw]``; ``x_world = R(q) x_body + p``. Used by
graph building and control, where gradients must flow to object poses.
"""

from __future__ import annotations

import torch


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    ax, ay, az, aw = a.unbind(-1)
    bx, by, bz, bw = b.unbind(-1)
    return torch.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        -1,
    )


def quat_conj(q: torch.Tensor) -> torch.Tensor:
    return torch.cat([-q[..., :3], q[..., 3:]], -1)


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate ``v`` ``[..., 3]`` by unit quaternions ``q`` ``[..., 4]`` (broadcasting)."""
    u = q[..., :3]
    w = q[..., 3:4]
    u, v = torch.broadcast_tensors(u, v)
    w = w.expand(u.shape[:-1] + (1,))
    t = 2.0 * torch.linalg.cross(u, v, dim=-1)
    return v + w * t + torch.linalg.cross(u, t, dim=-1)


def apply(pose: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Body points ``[..., 3]`` to the world under ``pose`` ``[..., 7]``."""
    return quat_rotate(pose[..., 3:], points) + pose[..., :3]


def apply_inverse(pose: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """World points ``[..., 3]`` to the body frame of ``pose`` ``[..., 7]``."""
    return quat_rotate(quat_conj(pose[..., 3:]), points - pose[..., :3])


def quat_to_rotvec(q: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Rotation vector of a unit quaternion, differentiable through the identity."""
    q = torch.where(q[..., 3:4] < 0, -q, q)
    v, w = q[..., :3], q[..., 3:4]
    s = torch.linalg.norm(v, dim=-1, keepdim=True)
    s_safe = torch.where(s > eps, s, torch.ones_like(s))
    angle = 2.0 * torch.atan2(s, w)
    # angle / s -> 2 / w as s -> 0 (and w -> 1): the limit keeps gradients finite at rest.
    scale = torch.where(s > eps, angle / s_safe, 2.0 / w.clamp_min(eps))
    return v * scale


def quat_from_rotvec(r: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    angle = torch.linalg.norm(r, dim=-1, keepdim=True)
    safe = torch.where(angle > eps, angle, torch.ones_like(angle))
    scale = torch.where(angle > eps, torch.sin(0.5 * angle) / safe, 0.5 - angle**2 / 48.0)
    return torch.cat([r * scale, torch.cos(0.5 * angle)], -1)


def velocities(a: torch.Tensor, b: torch.Tensor, dt: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """Linear and world angular velocity from pose ``a`` to ``b`` over ``dt`` (``[..., 3]`` each)."""
    v = (b[..., :3] - a[..., :3]) / dt
    w = quat_to_rotvec(quat_mul(b[..., 3:], quat_conj(a[..., 3:]))) / dt
    return v, w
