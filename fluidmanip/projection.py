"""Continuous collision projection for learned steps (the fix for the paper's tunnelling failure).

A network sees an object once per frame, so a wall that moves farther than the liquid's contact
range in one frame can jump over particles. After the learned step, every particle's path relative
to each object (from its old position in the old body frame to its new one in the new frame) is
checked against the object's surface (Warp BVH ray cast); a particle that crossed a front face is
put back on the side it came from, at the contact offset. With ``slip`` (the default) only the
normal part of its body-relative motion is undone: it lands on the face's offset plane with its
tangential motion kept, so walls do not act as glue; without, it stops where its path met the
face. A correction can leave the new path crossing another face (a concave corner, a second
object), so corrected particles are checked again, up to :data:`PASSES` passes; what still crosses
is carried with the body for that step. The learned simulator derives velocities from positions,
so the particle's next velocity is the corrected motion. The discrete part (which face) comes
from the BVH; the correction is rebuilt in torch from that face's plane, so gradients flow through
it to positions and poses.

A floor (a plane object, ``meshes.planes``) is its top face's whole plane, as the leak metric
(:func:`fluidmanip.evaluation.metrics.inside_solids`) and ``floor_catch`` take it: a particle that
goes from above it to below it is corrected wherever it lands, also beyond the edge of the floor's slab.

The default offset (:data:`OFFSET_SPACINGS`) is the ground truth's particle-to-surface rest distance,
half a spacing (:class:`fluidmanip.groundtruth.params.PBFParams` ``separation``).
"""

from __future__ import annotations

import torch

from fluidmanip.geometry import torch_pose
from fluidmanip.geometry.query import crossing_faces
from fluidmanip.graph.build import SceneMeshes

OFFSET_SPACINGS = 0.5  # default crossing offset in liquid spacings: the ground truth's wall rest distance
PASSES = 3  # correction passes per step: a corner can need two; what still crosses after them is carried


def default_offset(spacing: float) -> float:
    """The default crossing offset (m) for a liquid of lattice ``spacing`` (m)."""
    return OFFSET_SPACINGS * float(spacing)


def project_crossings(x_prev: torch.Tensor, x_next: torch.Tensor, pose_prev: torch.Tensor, pose_next: torch.Tensor,
                      meshes: SceneMeshes, offset: float, slip: bool = True,
                      passes: int = PASSES) -> tuple[torch.Tensor, int]:
    """``x_next`` ``[N, 3]`` with surface crossings undone; also the number of particles corrected.

    ``pose_prev`` / ``pose_next`` are ``[Q, 7]`` (frames t and t+1); ``offset`` is the distance (m) at which
    a corrected particle is placed in front of the crossed face; ``slip`` keeps the tangential part of its
    body-relative displacement (else it stops at the crossing point).

    A correction made against one face can leave the new path crossing another: in a concave corner (a cup's
    inner bottom edge) the point moved back in front of the side wall may lie under the bottom, and a particle
    put back in front of one object may now cross another. So the particles corrected in a pass are checked
    again, up to ``passes`` times; one that still crosses after the last pass is carried with the body it
    crosses (its body-frame position of frame t, at the new pose), which no path can cross.
    """
    n_all = x_next.shape[0]
    touched = torch.zeros(n_all, dtype=torch.bool, device=x_next.device)
    active = None  # every particle in the first pass, then those the last pass corrected
    for _ in range(max(1, passes)):
        x_next, hit = _one_pass(x_prev, x_next, pose_prev, pose_next, meshes, offset, slip, active)
        if hit.numel() == 0:
            break
        touched[hit] = True
        active = hit
    else:
        x_next = _carry_survivors(x_prev, x_next, pose_prev, pose_next, meshes, active)
    return x_next, int(touched.sum())


def _one_pass(x_prev, x_next, pose_prev, pose_next, meshes: SceneMeshes, offset: float, slip: bool,
              active: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
    """One pass over every object, checking the particles ``active`` (indices; None: all). Returns the corrected
    positions and the (unique) indices corrected."""
    planes = meshes.planes
    hits = []
    for k in range(meshes.num_objects):
        if planes is not None and bool(planes[k]):
            x_next, hit = _project_plane(x_prev, x_next, pose_prev[k], pose_next[k], meshes.vertices[k], offset, slip, active)
            hits.append(hit)
            continue
        idx = active if active is not None else None
        a = x_prev if idx is None else x_prev[idx]
        b = x_next if idx is None else x_next[idx]
        face = crossing_faces(meshes.bodies[k], pose_prev[k], pose_next[k], a, b)
        sel = torch.nonzero(face >= 0).squeeze(1)
        if sel.numel() == 0:
            continue
        hit = sel if idx is None else idx[sel]
        tri = meshes.vertices[k][meshes.faces[k][face[sel]]]  # [E, 3, 3] body frame
        n = torch.linalg.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], dim=-1)
        n = n / torch.linalg.norm(n, dim=-1, keepdim=True)
        fixed = _undo(torch_pose.apply_inverse(pose_prev[k], x_prev[hit]),
                      torch_pose.apply_inverse(pose_next[k], x_next[hit]), tri[:, 0], n, offset, slip)
        x_next = x_next.index_copy(0, hit, torch_pose.apply(pose_next[k], fixed))
        hits.append(hit)
    if not hits:
        return x_next, torch.zeros(0, dtype=torch.long, device=x_next.device)
    return x_next, torch.unique(torch.cat(hits))


def _carry_survivors(x_prev, x_next, pose_prev, pose_next, meshes: SceneMeshes, active: torch.Tensor) -> torch.Tensor:
    """Particles among ``active`` whose path still crosses an object move rigidly with it for this step."""
    for k in range(meshes.num_objects):
        if meshes.planes is not None and bool(meshes.planes[k]):
            p0 = torch_pose.apply_inverse(pose_prev[k], x_prev[active])
            p1 = torch_pose.apply_inverse(pose_next[k], x_next[active])
            top = meshes.vertices[k][:, 2].max()
            cross = ((p0[:, 2] >= top) & (p1[:, 2] < top)).detach()
        else:
            cross = crossing_faces(meshes.bodies[k], pose_prev[k], pose_next[k], x_prev[active], x_next[active]) >= 0
        sel = active[torch.nonzero(cross).squeeze(1)]
        if sel.numel():
            carried = torch_pose.apply(pose_next[k], torch_pose.apply_inverse(pose_prev[k], x_prev[sel]))
            x_next = x_next.index_copy(0, sel, carried)
    return x_next


def _undo(p0: torch.Tensor, p1: torch.Tensor, point: torch.Tensor, n: torch.Tensor, offset: float, slip: bool) -> torch.Tensor:
    """Body-frame end points ``[E, 3]`` of paths ``p0 -> p1`` that crossed the planes through ``point`` with unit
    normals ``n`` (``[E, 3]`` or ``[3]``), put ``offset`` in front of them."""
    if slip:
        # The end point moved back along the normal onto the plane offset in front of the face.
        depth = ((p1 - point) * n).sum(-1, keepdim=True) - offset
        return p1 - depth * n
    d = p1 - p0
    # Intersection of the body-relative path with the face's plane, then the offset along the normal.
    t = ((point - p0) * n).sum(-1, keepdim=True) / (d * n).sum(-1, keepdim=True)
    return p0 + t * d + offset * n


def _project_plane(x_prev: torch.Tensor, x_next: torch.Tensor, pose_prev: torch.Tensor, pose_next: torch.Tensor,
                   vertices: torch.Tensor, offset: float, slip: bool,
                   active: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Undo crossings of a floor's top face (the plane through its highest body-frame vertex, normal body +z) by
    the particles ``active`` (indices; None: all); also the indices corrected."""
    top = vertices[:, 2].max()
    idx = active if active is not None else torch.arange(x_next.shape[0], device=x_next.device)
    p0 = torch_pose.apply_inverse(pose_prev, x_prev[idx])
    p1 = torch_pose.apply_inverse(pose_next, x_next[idx])
    sel = torch.nonzero((p0[:, 2] >= top).detach() & (p1[:, 2] < top).detach()).squeeze(1)
    if sel.numel() == 0:
        return x_next, sel
    up = torch.zeros(3, dtype=x_next.dtype, device=x_next.device)
    up[2] = 1.0
    fixed = _undo(p0[sel], p1[sel], up * top, up, offset, slip)
    hit = idx[sel]
    return x_next.index_copy(0, hit, torch_pose.apply(pose_next, fixed)), hit
