"""Seeding liquid particles on a cubic lattice inside containers or boxes."""

from __future__ import annotations

import numpy as np
import warp as wp

from fluidmanip.errors import ConfigError
from fluidmanip.geometry import pose as pose_math
from fluidmanip.geometry.query import BodyMesh, closest_signed, pose_to_transform, to_body

# Directions (world) that must all hit a container for a point to count as inside it: the four
# horizontal ones and down. Up stays open, so open-topped vessels count as containers.
_ENCLOSING_DIRS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, -1]], dtype=np.float32)


@wp.kernel
def _classify(
    mesh: wp.uint64,
    xf: wp.transform,
    pts: wp.array(dtype=wp.vec3),
    clearance: float,
    dirs: wp.array(dtype=wp.vec3),
    clear: wp.array(dtype=wp.int32),
    enclosed: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    xb = to_body(xf, pts[i])
    found, c, n, d, face, u, v = closest_signed(mesh, xb, clearance)
    if found:
        clear[i] = 0
    else:
        # Nothing within the clearance; the pseudo-normal sign is only available near the
        # surface, so inside-ness far from it is decided by ray parity.
        inside = wp.mesh_query_point(mesh, xb, 1.0e6)
        clear[i] = wp.where(inside.result and inside.sign < 0.0, 0, 1)
    hits = int(0)
    inv = wp.transform_inverse(xf)
    for k in range(dirs.shape[0]):
        db = wp.transform_vector(inv, dirs[k])
        if wp.mesh_query_ray_anyhit(mesh, xb, db, 1.0e6):
            hits += 1
    enclosed[i] = wp.where(hits == dirs.shape[0], 1, 0)


def classify_points(body: BodyMesh, pose: np.ndarray, points: np.ndarray, clearance: float) -> tuple[np.ndarray, np.ndarray]:
    """For world ``points`` ``[N, 3]``: (clear of the solid by ``clearance``, enclosed by the body) as bool arrays."""
    pts = wp.array(np.ascontiguousarray(points, dtype=np.float32), dtype=wp.vec3, device=body.device)
    n = len(points)
    clear = wp.zeros(n, dtype=wp.int32, device=body.device)
    enclosed = wp.zeros(n, dtype=wp.int32, device=body.device)
    dirs = wp.array(_ENCLOSING_DIRS, dtype=wp.vec3, device=body.device)
    if n:
        wp.launch(_classify, n, inputs=[body.id, pose_to_transform(pose), pts, float(clearance), dirs], outputs=[clear, enclosed],
                  device=body.device)
    return clear.numpy().astype(bool), enclosed.numpy().astype(bool)


def lattice(lo: np.ndarray, hi: np.ndarray, spacing: float) -> np.ndarray:
    """World lattice sites ``[M, 3]`` with spacing ``spacing`` in the box ``[lo, hi]``, aligned to multiples of the spacing."""
    lo = np.ceil(np.asarray(lo) / spacing - 1e-9)
    hi = np.floor(np.asarray(hi) / spacing + 1e-9)
    axes = [np.arange(a, b + 1) * spacing for a, b in zip(lo, hi)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def lowest(points: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` lowest points (by z, ties broken by y then x), i.e. a liquid with a flat top."""
    order = np.lexsort((points[:, 0], points[:, 1], points[:, 2]))
    return points[order[:count]]


def seed_liquid(
    bodies: list[BodyMesh | None],
    poses: np.ndarray,
    container: int | None,
    count: int,
    spacing: float,
    clearance: float,
    box: tuple | None = None,
    taken: np.ndarray | None = None,
) -> np.ndarray:
    """Lattice particles ``[count, 3]`` (world) filling a container's cavity from the bottom, or a box.

    Args:
        bodies: one :class:`BodyMesh` per object, ``None`` for a floor plane (half-space ``z_b <= 0``).
        poses: ``[Q, 7]`` object poses.
        container: index of the body whose cavity is filled, or ``None`` to fill ``box``.
        count: number of particles.
        spacing: lattice spacing (m).
        clearance: minimum distance of a particle from any surface (m).
        box: ``((x0, y0, z0), (x1, y1, z1))`` world box, used when ``container`` is None.
        taken: ``[M, 3]`` particles already placed (other fills); sites closer than a spacing are skipped.
    """
    if container is not None:
        body = bodies[container]
        if body is None:
            raise ConfigError("a floor plane cannot be filled with liquid; name a container object")
        world = pose_math.apply(poses[container], body.vertices)
        lo, hi = world.min(0), world.max(0)
    else:
        if box is None:
            raise ConfigError("a liquid fill needs a container or a box")
        lo, hi = np.asarray(box[0], dtype=np.float64), np.asarray(box[1], dtype=np.float64)
    pts = lattice(lo, hi, spacing)
    keep = np.ones(len(pts), dtype=bool)
    for k, body in enumerate(bodies):
        if body is None:
            keep &= pose_math.apply_inverse(poses[k], pts)[:, 2] > clearance
            continue
        clear, enclosed = classify_points(body, poses[k], pts, clearance)
        keep &= clear
        if k == container:
            keep &= enclosed
    if taken is not None and len(taken):
        from scipy.spatial import cKDTree

        d, _ = cKDTree(taken).query(pts, k=1)
        keep &= d > 0.5 * spacing
    pts = pts[keep]
    if len(pts) < count:
        where = "the container" if container is not None else "the box"
        raise ConfigError(f"{where} holds only {len(pts)} particles at spacing {spacing} m, {count} were asked for; "
                          "ask for fewer particles or use a larger container")
    return lowest(pts, count)
