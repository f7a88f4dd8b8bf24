"""Continuous collision projection for learned steps (the fix for the paper's tunnelling failure).

A network sees an object once per frame, so a wall that moves farther than the liquid's contact
range in one frame can jump over particles. After the learned step, every particle's path relative
to each object (from its old position in the old body frame to its new one in the new frame) is
checked against the object's surface (Warp BVH ray cast); a particle that crossed a front face is
put back on the side it came from, at the contact offset. With ``slip`` (the default) only the
normal part of its body-relative motion is undone: it lands on the face's offset plane with its
tangential motion kept, so walls do not act as glue; without, it stops where its path met the
face. The learned simulator derives velocities from positions, so the particle's next velocity
is the corrected motion. The discrete part (which face) comes
from the BVH; the correction is rebuilt in torch from that face's plane, so gradients flow through
it to positions and poses.
"""

from __future__ import annotations

import torch

from fluidmanip.geometry import torch_pose
from fluidmanip.geometry.query import crossing_faces
from fluidmanip.graph.build import SceneMeshes


def project_crossings(x_prev: torch.Tensor, x_next: torch.Tensor, pose_prev: torch.Tensor, pose_next: torch.Tensor,
                      meshes: SceneMeshes, offset: float, slip: bool = True) -> tuple[torch.Tensor, int]:
    """``x_next`` ``[N, 3]`` with surface crossings undone; also the number of particles corrected.

    ``pose_prev`` / ``pose_next`` are ``[Q, 7]`` (frames t and t+1); ``offset`` is the distance (m) at which
    a corrected particle is placed in front of the crossed face; ``slip`` keeps the tangential part of its
    body-relative displacement (else it stops at the crossing point).
    """
    corrected = 0
    for k in range(meshes.num_objects):
        face = crossing_faces(meshes.bodies[k], pose_prev[k], pose_next[k], x_prev, x_next)
        hit = torch.nonzero(face >= 0).squeeze(1)
        if hit.numel() == 0:
            continue
        tri = meshes.vertices[k][meshes.faces[k][face[hit]]]  # [E, 3, 3] body frame
        n = torch.linalg.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], dim=-1)
        n = n / torch.linalg.norm(n, dim=-1, keepdim=True)
        p0 = torch_pose.apply_inverse(pose_prev[k], x_prev[hit])
        p1 = torch_pose.apply_inverse(pose_next[k], x_next[hit])
        if slip:
            # The end point moved back along the normal onto the plane offset in front of the face.
            depth = ((p1 - tri[:, 0]) * n).sum(-1, keepdim=True) - offset
            fixed = torch_pose.apply(pose_next[k], p1 - depth * n)
        else:
            d = p1 - p0
            # Intersection of the body-relative path with the face's plane, then the offset along the normal.
            t = ((tri[:, 0] - p0) * n).sum(-1, keepdim=True) / (d * n).sum(-1, keepdim=True)
            fixed = torch_pose.apply(pose_next[k], p0 + t * d + offset * n)
        x_next = x_next.index_copy(0, hit, fixed)
        corrected += int(hit.numel())
    return x_next, corrected
