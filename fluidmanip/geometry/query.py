"""Closest-point queries against rigid triangle meshes through Warp's BVH.

Every body keeps one :class:`BodyMesh`: a ``wp.Mesh`` built once from its body-frame vertices.
Query points are transformed into the body frame with the body's current pose, so a moving
body never needs a BVH refit. Posed queries (:func:`closest_points`, :func:`closest_faces`,
:func:`crossing_faces`) return world-frame results; the grid helpers near the end of the module
(:func:`unsigned_distances`, :func:`signed_distances`, :func:`ray_distances`) work on body-frame
points of an unposed mesh.

The Warp functions :func:`closest_signed` and :func:`to_body` are shared with the
ground-truth solver's kernels and the learned simulator's graph building.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp


from fluidmanip.warp_init import init as _init_warp

_init_warp()


def pose_to_transform(pose: np.ndarray) -> wp.transform:
    """``[7]`` pose (``[px,py,pz,qx,qy,qz,qw]``) as a ``wp.transform`` (same layout)."""
    p = np.asarray(pose, dtype=np.float64)
    return wp.transform(wp.vec3(*p[:3].tolist()), wp.quat(*p[3:].tolist()))


class BodyMesh:
    """A watertight triangle mesh in its body frame, uploaded to a Warp device.

    Args:
        vertices: ``[V, 3]`` body-frame vertex positions in metres.
        faces: ``[F, 3]`` vertex indices, outward (counter-clockwise) winding.
        device: Warp device name (``"cpu"``, ``"cuda"``, ``"cuda:0"``).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, device: str = "cpu"):
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        self.faces = np.ascontiguousarray(faces, dtype=np.int32)
        self.device = device
        self.points = wp.array(self.vertices, dtype=wp.vec3, device=device)
        self.indices = wp.array(self.faces.reshape(-1), dtype=wp.int32, device=device)
        self.mesh = wp.Mesh(points=self.points, indices=self.indices)

    @property
    def id(self) -> int:
        return self.mesh.id

    @classmethod
    def from_trimesh(cls, mesh, device: str = "cpu") -> "BodyMesh":
        return cls(np.asarray(mesh.vertices), np.asarray(mesh.faces), device=device)


@wp.func
def to_body(xf: wp.transform, x: wp.vec3):
    """World point to the body frame of transform ``xf``."""
    return wp.transform_point(wp.transform_inverse(xf), x)


@wp.func
def closest_signed(mesh: wp.uint64, x: wp.vec3, max_dist: float):
    """Closest surface point to body-frame ``x`` within ``max_dist``.

    Returns ``(found, closest, outward_normal, signed_distance, face, u, v)``, body frame.
    The sign (negative inside the solid) comes from the angle-weighted pseudo-normal, exact for
    watertight meshes. The normal is the unit direction from the closest point towards ``x``
    flipped to point out of the solid, or the face normal when ``x`` lies on the surface.
    """
    q = wp.mesh_query_point_sign_normal(mesh, x, max_dist)
    c = wp.vec3(0.0)
    n = wp.vec3(0.0, 0.0, 1.0)
    d = max_dist
    if q.result:
        c = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        delta = x - c
        dist = wp.length(delta)
        if dist > 1.0e-9:
            n = delta * (q.sign / dist)
        else:
            n = wp.mesh_eval_face_normal(mesh, q.face)
        d = dist * q.sign
    return q.result, c, n, d, q.face, q.u, q.v


@wp.kernel
def _closest_kernel(
    mesh: wp.uint64,
    xf: wp.transform,
    points: wp.array(dtype=wp.vec3),
    max_dist: float,
    out_point: wp.array(dtype=wp.vec3),
    out_normal: wp.array(dtype=wp.vec3),
    out_dist: wp.array(dtype=float),
    out_face: wp.array(dtype=wp.int32),
    out_uv: wp.array(dtype=wp.vec2),
):
    i = wp.tid()
    xb = to_body(xf, points[i])
    found, c, n, d, face, u, v = closest_signed(mesh, xb, max_dist)
    if found:
        out_point[i] = wp.transform_point(xf, c)
        out_normal[i] = wp.transform_vector(xf, n)
        out_dist[i] = d
        out_face[i] = face
        out_uv[i] = wp.vec2(u, v)
    else:
        out_point[i] = wp.vec3(0.0)
        out_normal[i] = wp.vec3(0.0)
        out_dist[i] = 1.0e30
        out_face[i] = -1
        out_uv[i] = wp.vec2(0.0)


@dataclass(frozen=True)
class ClosestPoints:
    """Result of :func:`closest_points` for ``N`` query points (world frame).

    Attributes:
        point: ``[N, 3]`` closest surface point.
        normal: ``[N, 3]`` unit outward normal at the closest point (pointing to the query side
            when the query is outside).
        signed_distance: ``[N]`` metres, negative inside the solid; ``inf`` where nothing lies
            within ``max_dist``.
        face: ``[N]`` face index, ``-1`` where nothing was found.
        bary: ``[N, 3]`` barycentric weights of the face's three vertices:
            ``point = sum_k bary[:, k] * vertex[faces[face, k]]`` (posed).
    """

    point: np.ndarray
    normal: np.ndarray
    signed_distance: np.ndarray
    face: np.ndarray
    bary: np.ndarray

    @property
    def found(self) -> np.ndarray:
        return self.face >= 0


def closest_points(body: BodyMesh, pose: np.ndarray, points: np.ndarray, max_dist: float = 1.0e3) -> ClosestPoints:
    """Closest points on ``body`` posed at ``pose`` ``[7]`` to world ``points`` ``[N, 3]``."""
    pts = np.ascontiguousarray(points, dtype=np.float32).reshape(-1, 3)
    n = len(pts)
    dev = body.device
    wpts = wp.array(pts, dtype=wp.vec3, device=dev)
    out_p = wp.empty(n, dtype=wp.vec3, device=dev)
    out_n = wp.empty(n, dtype=wp.vec3, device=dev)
    out_d = wp.empty(n, dtype=float, device=dev)
    out_f = wp.empty(n, dtype=wp.int32, device=dev)
    out_uv = wp.empty(n, dtype=wp.vec2, device=dev)
    if n:
        wp.launch(
            _closest_kernel,
            dim=n,
            inputs=[body.id, pose_to_transform(pose), wpts, float(max_dist)],
            outputs=[out_p, out_n, out_d, out_f, out_uv],
            device=dev,
        )
    face = out_f.numpy()
    uv = out_uv.numpy().astype(np.float64)
    # wp.mesh_eval_position(face, u, v) = u * v0 + v * v1 + (1 - u - v) * v2
    bary = np.stack([uv[:, 0], uv[:, 1], 1.0 - uv[:, 0] - uv[:, 1]], axis=-1)
    dist = out_d.numpy().astype(np.float64)
    dist[face < 0] = np.inf
    return ClosestPoints(out_p.numpy(), out_n.numpy(), dist, face, bary)



def closest_faces(body: BodyMesh, pose, points, max_dist: float):
    """Discrete part of a closest-point query for torch ``points`` ``[N, 3]``, run on their device.

    Returns ``(face [N] int64, uv [N, 2], signed_distance [N])`` tensors, face ``-1`` where nothing lies
    within ``max_dist`` (see :func:`closest_points` for ``uv``). No gradients flow through it: callers
    rebuild the closest point from the face and barycentric weights with posed vertices.
    ``pose`` is a ``[7]`` array or tensor; ``body`` must live on the points' device.
    """
    import torch

    n = points.shape[0]
    device = points.device
    pts = points.detach().to(torch.float32).contiguous()
    out_p = torch.empty((n, 3), dtype=torch.float32, device=device)
    out_n = torch.empty((n, 3), dtype=torch.float32, device=device)
    out_d = torch.empty(n, dtype=torch.float32, device=device)
    out_f = torch.empty(n, dtype=torch.int32, device=device)
    out_uv = torch.empty((n, 2), dtype=torch.float32, device=device)
    if hasattr(pose, "detach"):
        pose = pose.detach().cpu().double().numpy()
    if n:
        wp.launch(
            _closest_kernel,
            dim=n,
            inputs=[body.id, pose_to_transform(pose), wp.from_torch(pts, dtype=wp.vec3), float(max_dist)],
            outputs=[wp.from_torch(out_p, dtype=wp.vec3), wp.from_torch(out_n, dtype=wp.vec3), wp.from_torch(out_d),
                     wp.from_torch(out_f), wp.from_torch(out_uv, dtype=wp.vec2)],
            device=body.device,
        )
    return out_f.long(), out_uv, out_d


# ---------------------------------------------------------------------------------------------
# distance and ray queries over arrays of body-frame points (no pose, no gradients)


@wp.kernel
def _unsigned_distance_kernel(mesh: wp.uint64, pts: wp.array(dtype=wp.vec3), max_dist: float, out: wp.array(dtype=float)):
    tid = wp.tid()
    p = pts[tid]
    q = wp.mesh_query_point_no_sign(mesh, p, max_dist)
    d = max_dist
    if q.result:
        d = wp.length(p - wp.mesh_eval_position(mesh, q.face, q.u, q.v))
    out[tid] = d


@wp.kernel
def _signed_distance_kernel(mesh: wp.uint64, pts: wp.array(dtype=wp.vec3), max_dist: float, out: wp.array(dtype=float)):
    tid = wp.tid()
    p = pts[tid]
    q = wp.mesh_query_point_sign_parity(mesh, p, max_dist, 3, 0.1)
    d = max_dist
    s = 1.0
    if q.result:
        d = wp.length(p - wp.mesh_eval_position(mesh, q.face, q.u, q.v))
        s = q.sign
    else:
        # beyond max_dist: still classify inside/outside by ray parity
        cnt = wp.mesh_query_ray_count_intersections(mesh, p, wp.normalize(wp.vec3(1.0, 0.93, 1.07)), -1)
        if cnt % 2 == 1:
            s = -1.0
    out[tid] = wp.where(s < 0.0, -d, d)


@wp.kernel
def _ray_distance_kernel(
    mesh: wp.uint64,
    starts: wp.array(dtype=wp.vec3),
    dirs: wp.array(dtype=wp.vec3),
    max_t: float,
    out: wp.array(dtype=float),
):
    tid = wp.tid()
    d = wp.normalize(dirs[tid])
    q = wp.mesh_query_ray(mesh, starts[tid], d, max_t, -1)
    t = -1.0
    if q.result:
        t = q.t
    out[tid] = t


_POINT_CHUNK = 4_000_000  # points per launch


def _point_query(kernel, body: BodyMesh, points: np.ndarray, max_dist: float) -> np.ndarray:
    points = np.ascontiguousarray(np.asarray(points, dtype=np.float32).reshape(-1, 3))
    out = np.empty(len(points), dtype=np.float32)
    if len(points) == 0 or len(body.faces) == 0:
        out[:] = max_dist
        return out.astype(np.float64)
    dev = body.device
    for s in range(0, len(points), _POINT_CHUNK):
        p = wp.array(points[s : s + _POINT_CHUNK], dtype=wp.vec3, device=dev)
        o = wp.empty(len(p), dtype=float, device=dev)
        wp.launch(kernel, dim=len(p), inputs=[body.id, p, float(max_dist), o], device=dev)
        out[s : s + _POINT_CHUNK] = o.numpy()
    return out.astype(np.float64)


def unsigned_distances(body: BodyMesh, points: np.ndarray, max_dist: float = 1.0) -> np.ndarray:
    """Distance (m) from each body-frame point ``[N, 3]`` to the nearest triangle of ``body``,
    clamped at ``max_dist``; ``[N]`` float64."""
    return _point_query(_unsigned_distance_kernel, body, points, max_dist)


def signed_distances(body: BodyMesh, points: np.ndarray, max_dist: float = 1.0) -> np.ndarray:
    """Signed distance (m) of each body-frame point ``[N, 3]``, negative inside the closed ``body``;
    magnitude clamped at ``max_dist``; ``[N]`` float64.

    Inside/outside is decided by ray-crossing parity, so it does not depend on the winding, but
    the mesh must be closed.
    """
    return _point_query(_signed_distance_kernel, body, points, max_dist)


def ray_distances(body: BodyMesh, starts: np.ndarray, dirs: np.ndarray, max_t: float = 10.0) -> np.ndarray:
    """Distance (m) along each body-frame ray (``starts``, ``dirs`` ``[N, 3]``, any length, ``dirs``
    broadcast to ``starts``) to its first hit on ``body``; ``inf`` on a miss or beyond ``max_t``."""
    starts = np.ascontiguousarray(np.asarray(starts, dtype=np.float32).reshape(-1, 3))
    dirs = np.ascontiguousarray(np.broadcast_to(np.asarray(dirs, dtype=np.float32), starts.shape))
    dev = body.device
    s = wp.array(starts, dtype=wp.vec3, device=dev)
    d = wp.array(dirs, dtype=wp.vec3, device=dev)
    o = wp.empty(len(starts), dtype=float, device=dev)
    wp.launch(_ray_distance_kernel, dim=len(starts), inputs=[body.id, s, d, float(max_t), o], device=dev)
    t = o.numpy().astype(np.float64)
    t[t < 0.0] = np.inf
    return t


@wp.kernel
def _crossing_kernel(
    mesh: wp.uint64,
    xf0: wp.transform,
    xf1: wp.transform,
    x0: wp.array(dtype=wp.vec3),
    x1: wp.array(dtype=wp.vec3),
    out_face: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    p0 = to_body(xf0, x0[i])
    p1 = to_body(xf1, x1[i])
    d = p1 - p0
    length = wp.length(d)
    face = int(-1)
    if length > 1.0e-12:
        ray = wp.mesh_query_ray(mesh, p0, d / length, length)
        if ray.result and ray.sign > 0.0:
            face = ray.face
    out_face[i] = face


def crossing_faces(body: BodyMesh, pose0, pose1, x0, x1):
    """For torch points moving from ``x0`` (body at ``pose0``) to ``x1`` (body at ``pose1``), world ``[N, 3]``:
    the face ``[N]`` (int64, ``-1`` if none) whose front the body-relative path ``x0 -> x1`` crosses first.

    This is the continuous collision check of the ground truth, for a learned step: a particle that
    a fast wall jumped over in one frame crosses that wall's front face in the body frame.
    """
    import torch

    n = x0.shape[0]
    device = x0.device
    out = torch.full((n,), -1, dtype=torch.int32, device=device)
    if hasattr(pose0, "detach"):
        pose0 = pose0.detach().cpu().double().numpy()
    if hasattr(pose1, "detach"):
        pose1 = pose1.detach().cpu().double().numpy()
    if n:
        a = x0.detach().to(torch.float32).contiguous()
        b = x1.detach().to(torch.float32).contiguous()
        wp.launch(_crossing_kernel, dim=n, inputs=[body.id, pose_to_transform(pose0), pose_to_transform(pose1),
                                                  wp.from_torch(a, dtype=wp.vec3), wp.from_torch(b, dtype=wp.vec3)],
                  outputs=[wp.from_torch(out)], device=body.device)
    return out.long()
