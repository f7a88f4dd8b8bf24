"""Fast, dependency-light rendering of particle trajectories with moving rigid meshes.

Everything here draws with matplotlib's Agg backend only (no OpenGL, no display, no pyplot state):
an orthographic camera projects the world to 2-D, meshes become translucent flat-shaded polygons
and particles a depth-shaded 2-D scatter. It is meant for README pictures, demo videos (ground
truth | learned side by side) and paper-style snapshot grids, not for photorealism.

Frames and units: positions and mesh vertices are in metres; particle positions are world-frame,
mesh vertices are body-frame and placed in the world by per-frame poses
(``[px, py, pz, qx, qy, qz, qw]``, see :mod:`fluidmanip.geometry.pose`). The world is z-up.

Depth ordering. Matplotlib has no depth buffer, so the scene is drawn as a painter's algorithm in
``n_slabs`` depth slabs, far to near. Every slab draws, in order, the mesh triangles that face
away from the camera, the particles, then the triangles that face the camera and the meshes'
feature edges. A camera-facing triangle is sorted by its *nearest* vertex and a back-facing one
by its *farthest*, which is conservative for containment: a particle inside a closed translucent
container is always drawn after the container's far walls and before its near walls, so liquid
inside a jug looks inside it. (A particle outside and in front of a large camera-facing
triangle may get tinted by it; with translucent walls that is hard to notice.) To keep triangles
small enough for this sort, meshes are refined once (conforming midpoint splits of long edges,
within a face budget of ``max(4 F, F + 4096)``). The slab boundaries are fixed depths relative to
the camera centre (``±0.8 extent``), so they do not flicker from frame to frame.

Speed. Triangles with the same slab, facing, object and quantised Lambert shade are filled as one
compound path holding only the group's outline: edges shared by two triangles of a group cancel
and the rest are chained into closed loops, all vectorised in numpy. Agg's cost grows with the
edge length it rasterises, so this is several times faster than drawing every triangle, and
shared edges leave no anti-aliasing seams. Artists are created once per axes and updated per
frame; panels that show the same objects at the same frame and camera share the mesh work.

Objects flagged ``is_floor`` are not drawn as meshes: their top face is drawn as a plane with a
grid, clipped to the neighbourhood of the view, under everything else, and they are left out of
camera fitting (the floor box is much larger than the scene).

All writers create parent directories and write atomically: a temporary file in the destination
directory that replaces the destination with :func:`os.replace` only once it is complete.
"""

from __future__ import annotations

import contextlib
import math
import os
import queue
import tempfile
import threading
import weakref
from dataclasses import dataclass
from typing import Iterator, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection, PolyCollection
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.path import Path

from fluidmanip.errors import ConfigError, DataError, MeshError
from fluidmanip.geometry.pose import apply, quat_normalize, quat_rotate, quat_to_matrix

__all__ = [
    "RenderObject",
    "Camera",
    "fit_camera",
    "render_frame",
    "render_snapshots",
    "render_video",
    "plot_curves",
    "DEFAULT_PARTICLE_COLOR",
]

DEFAULT_PARTICLE_COLOR = (0.12, 0.42, 0.88)
"""Water blue used for particles when no colour is given."""

_BACKGROUND = (1.0, 1.0, 1.0)
_FLOOR_COLOR = (0.90, 0.90, 0.88)
_FLOOR_GRID_COLOR = (0.74, 0.74, 0.72)
_N_SHADES = 12  # quantisation levels of the Lambert shade (one compound path per level)
_AMBIENT = 0.38
_LIGHT_CAM = np.array([-0.35, 0.6, 0.72])  # light direction in camera coordinates (right, up, toward eye)
_HEADER_FRAC = 0.09  # fraction of a panel's height kept free for its title
_FEATURE_ANGLE_DEG = 35.0

Panels = Sequence[tuple[str, np.ndarray]]


# --------------------------------------------------------------------------------------------
# Scene description
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RenderObject:
    """A rigid triangle mesh and its world pose in every frame.

    Attributes:
        name: label (used in error messages).
        vertices: ``[V, 3]`` float, body-frame vertex positions in metres.
        faces: ``[F, 3]`` int, vertex indices per triangle; outward-facing counter-clockwise
            winding gives the best front/back classification (inconsistent winding still renders,
            just with less exact depth ordering).
        poses: ``[T, 7]`` world poses ``[px, py, pz, qx, qy, qz, qw]`` per frame
            (``x_world = R(q) x_body + p``). A single pose ``[7]`` or ``[1, 7]`` means a static
            object and is used for every frame. Quaternions are normalised here.
        color: any matplotlib colour; the base colour of the Lambert shading.
        is_floor: draw as a ground plane (top face of the mesh's body-frame bounding box, with a
            grid, clipped around the view) and ignore in :func:`fit_camera`.
        opacity: alpha of camera-facing triangles in ``(0, 1]``; far walls use ``0.8 *`` this.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    poses: np.ndarray
    color: object = (0.6, 0.6, 0.65)
    is_floor: bool = False
    opacity: float = 0.28

    def __post_init__(self) -> None:
        vertices = np.array(self.vertices, dtype=np.float64)  # a copy: it is made read-only below
        if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
            raise MeshError(f"render object {self.name!r}: vertices must have shape [V, 3], got {vertices.shape}")
        if not np.all(np.isfinite(vertices)):
            raise MeshError(f"render object {self.name!r}: vertices contain NaN or inf")
        faces = np.asarray(self.faces)
        if faces.size == 0:
            faces = faces.reshape(0, 3)
        if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
            raise MeshError(f"render object {self.name!r}: faces must be an integer array [F, 3], got {faces.dtype} {faces.shape}")
        faces = faces.astype(np.int64)
        if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
            raise MeshError(f"render object {self.name!r}: face indices must lie in [0, {len(vertices)})")
        poses = np.asarray(self.poses, dtype=np.float64)
        if poses.ndim == 1:
            poses = poses[None]
        if poses.ndim != 2 or poses.shape[1] != 7 or len(poses) == 0:
            raise DataError(f"render object {self.name!r}: poses must have shape [T, 7], got {np.shape(self.poses)}")
        if not np.all(np.isfinite(poses)) or np.any(np.linalg.norm(poses[:, 3:], axis=1) < 1e-12):
            raise DataError(f"render object {self.name!r}: poses must be finite with non-zero quaternions")
        poses = np.concatenate([poses[:, :3], quat_normalize(poses[:, 3:])], axis=1)
        try:
            to_rgba(self.color)
        except ValueError as exc:
            raise ConfigError(f"render object {self.name!r}: invalid color {self.color!r}") from exc
        if not 0.0 < float(self.opacity) <= 1.0:
            raise ConfigError(f"render object {self.name!r}: opacity must be in (0, 1], got {self.opacity}")
        for arr in (vertices, faces, poses):
            arr.setflags(write=False)
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "faces", faces)
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "opacity", float(self.opacity))

    @property
    def num_frames(self) -> int:
        """Number of poses (1 for a static object)."""
        return len(self.poses)

    def pose(self, frame_index: int) -> np.ndarray:
        """World pose ``[7]`` at ``frame_index`` (the single pose of a static object)."""
        if len(self.poses) == 1:
            return self.poses[0]
        if not 0 <= frame_index < len(self.poses):
            raise DataError(f"render object {self.name!r} has {len(self.poses)} poses; frame {frame_index} is out of range")
        return self.poses[frame_index]

    def world_vertices(self, frame_index: int) -> np.ndarray:
        """World-frame vertices ``[V, 3]`` (metres) at ``frame_index``."""
        return apply(self.pose(frame_index), self.vertices)


@dataclass(frozen=True)
class Camera:
    """An orthographic camera.

    Attributes:
        azimuth_deg: rotation of the eye about the world z axis, degrees, matplotlib's
            ``view_init`` convention (the eye sits along ``(cos el cos az, cos el sin az, sin el)``).
        elevation_deg: eye height angle above the xy plane, degrees.
        center: ``[3]`` world point (metres) at the middle of the view; ``None`` = fit per frame.
            Stored as a tuple of floats.
        extent: side (metres) of the square around ``center`` in the view plane that is always
            visible; the panel shows more along its longer side. ``None`` = fit per frame.
    """

    azimuth_deg: float = -60.0
    elevation_deg: float = 20.0
    center: tuple[float, float, float] | None = None
    extent: float | None = None

    def __post_init__(self) -> None:
        if self.center is not None:
            c = np.asarray(self.center, dtype=np.float64).reshape(-1)
            if c.shape != (3,) or not np.all(np.isfinite(c)):
                raise ConfigError(f"camera center must be 3 finite numbers, got {self.center!r}")
            object.__setattr__(self, "center", tuple(float(v) for v in c))
        if self.extent is not None:
            if not (math.isfinite(float(self.extent)) and float(self.extent) > 0.0):
                raise ConfigError(f"camera extent must be a positive number of metres, got {self.extent!r}")
            object.__setattr__(self, "extent", float(self.extent))
        object.__setattr__(self, "azimuth_deg", float(self.azimuth_deg))
        object.__setattr__(self, "elevation_deg", float(self.elevation_deg))

    @property
    def is_fitted(self) -> bool:
        """Whether both ``center`` and ``extent`` are set."""
        return self.center is not None and self.extent is not None

    @property
    def basis(self) -> np.ndarray:
        """``[3, 3]`` rows: screen right, screen up, and the unit vector toward the eye (world frame)."""
        return _basis(self.azimuth_deg, self.elevation_deg)

    def project(self, points: np.ndarray) -> np.ndarray:
        """World points ``[..., 3]`` to ``[..., 3]`` = (screen x, screen y, depth) in metres relative to
        ``center`` (origin if unset); larger depth is nearer the eye."""
        c = np.zeros(3) if self.center is None else np.asarray(self.center)
        return (np.asarray(points, dtype=np.float64) - c) @ self.basis.T


def _basis(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    toward_eye = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    right = np.array([-math.sin(az), math.cos(az), 0.0])
    up = np.cross(toward_eye, right)
    return np.stack([right, up, toward_eye])


def _visible_half_sizes(extent: float, aspect: float) -> tuple[float, float]:
    """Half width and half height (metres) shown by a panel of pixel aspect ``w / h``."""
    return 0.5 * extent * max(aspect, 1.0), 0.5 * extent * max(1.0 / aspect, 1.0)


def _as_trajectory_list(trajectories) -> list[np.ndarray]:
    if isinstance(trajectories, np.ndarray):
        trajectories = [trajectories]
    out = []
    for traj in trajectories:
        traj = np.asarray(traj)
        if traj.ndim == 2:
            traj = traj[None]
        if traj.ndim != 3 or traj.shape[2] != 3:
            raise DataError(f"particle trajectories must have shape [T, N, 3], got {traj.shape}")
        out.append(traj)
    return out


def fit_camera(
    trajectories,
    objects: Sequence[RenderObject] = (),
    azimuth_deg: float = -60.0,
    elevation_deg: float = 20.0,
    *,
    frames: Sequence[int] | None = None,
    aspect: float = 1.0,
    margin: float = 1.12,
    outlier_fraction: float = 0.0,
    max_points: int = 2_000_000,
) -> Camera:
    """A :class:`Camera` whose view holds every particle and every non-floor object in all frames.

    Args:
        trajectories: one ``[T, N, 3]`` (or ``[N, 3]``) world-frame array in metres, or a sequence
            of them (e.g. the ground-truth and learned panels), possibly with different ``N``.
        objects: render objects; those with ``is_floor`` are ignored.
        azimuth_deg, elevation_deg: viewing direction, as in :class:`Camera`.
        frames: frame indices to consider (default: all frames of each trajectory and object).
        aspect: pixel width / height of the panel the camera is for; wider panels get a tighter
            ``extent`` because they show more horizontally.
        margin: multiplicative padding (> 1) around the tight bounds.
        outlier_fraction: fraction of particle positions ignored at either end of each screen
            axis (e.g. ``1e-3``, so a few diverging particles of a learned rollout do not shrink
            the picture); objects are always framed whole.
        max_points: positions considered at most per trajectory or object (frames are subsampled
            evenly beyond).

    Non-finite particle positions are skipped. With nothing to frame, the view is a 1 m square
    around the origin.
    """
    if not aspect > 0 or not margin > 0 or not 0.0 <= outlier_fraction < 0.5:
        raise ConfigError(f"fit_camera: need aspect > 0, margin > 0 and 0 <= outlier_fraction < 0.5, "
                          f"got {aspect}, {margin}, {outlier_fraction}")
    basis = _basis(azimuth_deg, elevation_deg)
    chunks = []
    for traj in _as_trajectory_list(trajectories):
        t_idx = np.arange(len(traj)) if frames is None else np.asarray([f for f in frames if -len(traj) <= f < len(traj)], dtype=int)
        n = traj.shape[1]
        if n == 0 or len(t_idx) == 0:
            continue
        step = max(1, int(math.ceil(len(t_idx) * n / max_points)))
        pts = np.asarray(traj[t_idx[::step]], dtype=np.float64).reshape(-1, 3)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        chunks.append(pts)
    particle_chunks, chunks = chunks, []
    for obj in objects:
        if obj.is_floor:
            continue
        if obj.num_frames == 1:
            pose_idx = np.zeros(1, dtype=int)
        elif frames is None:
            pose_idx = np.arange(obj.num_frames)
        else:
            pose_idx = np.unique([f % obj.num_frames for f in frames if -obj.num_frames <= f < obj.num_frames]).astype(int)
        step = max(1, int(math.ceil(len(pose_idx) * len(obj.vertices) / max_points)))
        chunks.append(apply(obj.poses[pose_idx[::step], None, :], obj.vertices[None]).reshape(-1, 3))
    bounds = []
    if particle_chunks:
        scr = np.concatenate(particle_chunks) @ basis.T
        if len(scr) and outlier_fraction > 0.0:
            bounds += [np.quantile(scr, outlier_fraction, axis=0), np.quantile(scr, 1.0 - outlier_fraction, axis=0)]
        elif len(scr):
            bounds += [scr.min(0), scr.max(0)]
    if chunks:
        scr = np.concatenate(chunks) @ basis.T
        bounds += [scr.min(0), scr.max(0)]
    if not bounds:
        return Camera(azimuth_deg, elevation_deg, center=(0.0, 0.0, 0.0), extent=1.0)
    lo, hi = np.min(bounds, axis=0), np.max(bounds, axis=0)
    mid = 0.5 * (lo + hi)
    center = mid @ basis  # screen midpoint, depth midpoint, back to world
    span_x, span_y = hi[0] - lo[0], hi[1] - lo[1]
    extent = max(span_x / max(aspect, 1.0), span_y / max(1.0 / aspect, 1.0)) * margin
    extent = max(extent, 1e-3)
    return Camera(azimuth_deg, elevation_deg, center=tuple(center), extent=extent)


# --------------------------------------------------------------------------------------------
# Per-axes renderer (artists created once, updated per frame)
# --------------------------------------------------------------------------------------------


_MOVETO, _LINETO = Path.MOVETO, Path.LINETO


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


def _object_cache(obj: RenderObject) -> _ObjectCache:
    cache = _OBJECT_CACHE.get(obj)
    if cache is None:
        cache = _OBJECT_CACHE[obj] = _ObjectCache(obj)
    return cache


def _cycle_order(succ: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For a permutation ``succ`` of edge ids: (the smallest id in each element's cycle, the number of
    steps from each element to the last element of its cycle before that smallest id)."""
    n = len(succ)
    steps = max(1, int(math.ceil(math.log2(n + 1))))
    rep = np.arange(n)
    s = succ
    for _ in range(steps):
        rep = np.minimum(rep, rep[s])
        s = s[s]
    last = succ == rep  # its successor starts the cycle again
    dist = np.where(last, 0, 1)
    nxt = np.where(last, np.arange(n), succ)
    for _ in range(steps):
        dist = dist + dist[nxt]
        nxt = nxt[nxt]
    return rep, dist


class _MeshFrame:
    """The mesh artists' content for one frame: per slab, back/front fill paths and colours and
    feature-edge paths and colours."""

    def __init__(self, n_slabs: int) -> None:
        self.fill_paths = [[[], []] for _ in range(n_slabs)]
        self.fill_colors = [[np.zeros((0, 4)), np.zeros((0, 4))] for _ in range(n_slabs)]
        self.edge_paths = [[] for _ in range(n_slabs)]
        self.edge_colors = [np.zeros((0, 4)) for _ in range(n_slabs)]


class _Scene:
    """Static, concatenated mesh data of a list of objects, with a one-frame memo so that panels
    showing the same objects (ground truth | learned) share the mesh work of each frame."""

    def __init__(self, objects: Sequence[RenderObject]) -> None:
        self.objects = list(objects)
        caches = [_object_cache(o) for o in self.objects]
        self.floors = [(o, c) for o, c in zip(self.objects, caches) if o.is_floor]
        self.meshes = [(o, c) for o, c in zip(self.objects, caches) if not o.is_floor and len(c.faces)]
        self.edged = [(o, c) for o, c in zip(self.objects, caches) if not o.is_floor and len(c.edges)]
        cs = [c for _, c in self.meshes]
        self.v_off = np.cumsum([0] + [len(c.vertices) for c in cs])
        self.f_off = np.cumsum([0] + [len(c.faces) for c in cs])
        nv = int(self.v_off[-1])
        if cs:
            faces = np.concatenate([c.faces + o for c, o in zip(cs, self.v_off[:-1])])
            self.face_object = np.concatenate([np.full(len(c.faces), i) for i, c in enumerate(cs)])
            self.vertices = [c.vertices for c in cs]
            self.normals = [c.normals for c in cs]
        else:
            faces = np.zeros((0, 3), np.int64)
            self.face_object = np.zeros(0, np.int64)
        self.faces = faces
        # half-edges j*F + i: face i, corner j -> j+1, and the twin across a manifold edge
        nf = len(faces)
        self.he_face = np.tile(np.arange(nf), 3)
        self.he_a = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2]])
        self.he_b = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0]])
        lo, hi = np.minimum(self.he_a, self.he_b), np.maximum(self.he_a, self.he_b)
        order = np.argsort(lo * (nv + 1) + hi, kind="stable")
        key = (lo * (nv + 1) + hi)[order]
        twin = np.full(3 * nf, -1, dtype=np.int64)
        if len(key) >= 2:
            same_next = key[1:] == key[:-1]
            pair = same_next.copy()
            pair[1:] &= ~same_next[:-1]  # a run of exactly two equal keys
            if len(pair) >= 2:
                pair[:-1] &= ~same_next[1:]
            i = np.flatnonzero(pair)
            twin[order[i]] = order[i + 1]
            twin[order[i + 1]] = order[i]
        self.he_twin = twin
        has = twin >= 0
        self.he_opp = np.zeros(3 * nf, bool)
        self.he_opp[has] = self.he_a[has] == self.he_b[twin[has]]
        self.n_obj = len(cs)
        lv = _AMBIENT + (1.0 - _AMBIENT) * (np.arange(_N_SHADES) + 0.5) / _N_SHADES
        self.level_rgba = np.zeros((max(len(cs), 1), _N_SHADES, 2, 4))  # object, shade level, front
        for i, (o, c) in enumerate(self.meshes):
            self.level_rgba[i, :, :, :3] = np.clip(c.rgb[None] * lv[:, None] * 1.08, 0.0, 1.0)[:, None]
            self.level_rgba[i, :, 0, 3] = 0.8 * o.opacity
            self.level_rgba[i, :, 1, 3] = o.opacity
        self._memo_key = None
        self._memo: _MeshFrame | None = None

    def frame(self, frame_index: int, camera: Camera, n_slabs: int) -> _MeshFrame:
        key = (frame_index, camera, n_slabs)
        if key != self._memo_key:
            self._memo = self._compute(frame_index, camera, n_slabs)
            self._memo_key = key
        return self._memo

    @staticmethod
    def slab_cuts(camera: Camera, n_slabs: int) -> np.ndarray:
        """Depth cuts between slabs: fixed for a camera, so slabs do not flicker from frame to frame."""
        return np.linspace(-0.8 * camera.extent, 0.8 * camera.extent, n_slabs + 1)[1:-1]

    def _compute(self, frame_index: int, camera: Camera, n_slabs: int) -> _MeshFrame:
        out = _MeshFrame(n_slabs)
        basis = camera.basis
        center = np.asarray(camera.center)
        cuts = self.slab_cuts(camera, n_slabs)
        if self.meshes:
            pv = np.empty((int(self.v_off[-1]), 3))
            n_cam = np.empty((int(self.f_off[-1]), 3))
            for i, (o, _) in enumerate(self.meshes):
                pose = o.pose(frame_index)
                m = quat_to_matrix(pose[3:]).T @ basis.T  # body -> camera coordinates
                pv[self.v_off[i] : self.v_off[i + 1]] = self.vertices[i] @ m + (pose[:3] - center) @ basis.T
                n_cam[self.f_off[i] : self.f_off[i + 1]] = self.normals[i] @ m
            faces = self.faces
            depth = pv[:, 2][faces]
            front = n_cam[:, 2] > 0.0
            tri_key = np.where(front, depth.max(1), depth.min(1))
            light = _LIGHT_CAM / np.linalg.norm(_LIGHT_CAM)
            level = np.minimum((np.abs(n_cam @ light) * _N_SHADES).astype(np.int64), _N_SHADES - 1)
            slab = np.searchsorted(cuts, tri_key, side="right")
            group = ((slab * 2 + front) * self.n_obj + self.face_object) * _N_SHADES + level
            self._fill(out, pv[:, :2], group)
        for i, (o, c) in enumerate(self.edged):
            pose = o.pose(frame_index)
            m = quat_to_matrix(pose[3:]).T @ basis.T
            seg = (c.edge_vertices[c.edges.reshape(-1)] @ m + (pose[:3] - center) @ basis.T).reshape(-1, 2, 3)
            facing = (c.edge_normals[c.edge_faces.reshape(-1)] @ m[:, 2]).reshape(-1, 2)
            efront = np.any(facing > 0.0, axis=1)
            d = seg[:, :, 2]
            eslab = np.searchsorted(cuts, np.where(efront, d.max(1), d.min(1)), side="right")
            order = np.argsort(eslab, kind="stable")
            eslab = eslab[order]
            verts = seg[order][:, :, :2].reshape(-1, 2)
            bounds = np.concatenate([[0], np.flatnonzero(eslab[1:] != eslab[:-1]) + 1, [len(eslab)]])
            for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
                s = int(eslab[a])
                codes = np.tile(np.array([_MOVETO, _LINETO], dtype=Path.code_type), b - a)
                out.edge_paths[s].append(Path(verts[2 * a : 2 * b], codes, readonly=True))
                out.edge_colors[s] = np.concatenate([out.edge_colors[s], c.edge_rgba[None]])
        return out

    def _fill(self, out: _MeshFrame, xy: np.ndarray, group: np.ndarray) -> None:
        """One compound path per triangle group: the group's outline (see module docstring)."""
        f = self.faces
        p0, p1, p2 = xy[f[:, 0]], xy[f[:, 1]], xy[f[:, 2]]
        flip = (p1[:, 0] - p0[:, 0]) * (p2[:, 1] - p0[:, 1]) - (p1[:, 1] - p0[:, 1]) * (p2[:, 0] - p0[:, 0]) < 0.0
        hf = self.he_face
        hg = group[hf]
        hflip = flip[hf]
        twin = self.he_twin
        has = twin >= 0
        tw = np.where(has, twin, 0)
        # a half-edge cancels against its twin when both are in one group and run opposite ways
        cancel = has & (hg == hg[tw]) & (self.he_opp == (hflip == hflip[tw]))
        keep = ~cancel
        ea = np.where(hflip, self.he_b, self.he_a)[keep]
        eb = np.where(hflip, self.he_a, self.he_b)[keep]
        eg = hg[keep]
        if len(eg) == 0:
            return
        nv = len(xy)
        # every vertex of a group has as many outgoing as incoming edges: pair them into loops
        succ = np.empty(len(eg), dtype=np.int64)
        succ[np.argsort(eg * nv + eb, kind="stable")] = np.argsort(eg * nv + ea, kind="stable")
        rep, dist = _cycle_order(succ)
        order = np.lexsort((-dist, rep, eg))
        verts = xy[ea[order]]
        codes = np.where(rep[order] == order, _MOVETO, _LINETO).astype(Path.code_type)
        eg = eg[order]
        cuts = np.flatnonzero(eg[1:] != eg[:-1]) + 1
        starts = np.concatenate([[0], cuts])
        ends = np.concatenate([cuts, [len(eg)]])
        gids = eg[starts]
        rest, lev = np.divmod(gids, _N_SHADES)
        rest, obj = np.divmod(rest, self.n_obj)
        slab, side = np.divmod(rest, 2)
        colors = self.level_rgba[obj, lev, side]
        for s in np.unique(slab).tolist():
            for fr in (0, 1):
                sel = np.flatnonzero((slab == s) & (side == fr))
                if len(sel):
                    out.fill_paths[s][fr] = [Path(verts[starts[i] : ends[i]], codes[starts[i] : ends[i]], readonly=True)
                                             for i in sel.tolist()]
                    out.fill_colors[s][fr] = colors[sel]


_SCENES: dict[tuple, _Scene] = {}


def _scene(objects: Sequence[RenderObject]) -> _Scene:
    """The cached :class:`_Scene` of ``objects`` (a few recent ones are kept; a scene holds its
    objects, so their ids cannot be reused while it is cached)."""
    key = tuple(id(o) for o in objects)
    scene = _SCENES.get(key)
    if scene is None:
        while len(_SCENES) >= 4:
            _SCENES.pop(next(iter(_SCENES)))
        scene = _SCENES[key] = _Scene(objects)
    return scene


def _nice_step(span: float) -> float:
    raw = max(span, 1e-6) / 8.0
    p = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * p >= raw:
            return m * p
    return 10.0 * p


def _estimate_spacing(positions: np.ndarray, rng_seed: int = 0) -> float | None:
    """Median nearest-neighbour distance (metres) of a subsample of particles."""
    n = len(positions)
    if n < 2:
        return None
    rng = np.random.default_rng(rng_seed)
    queries = positions[rng.choice(n, size=min(n, 256), replace=False)].astype(np.float32)
    ref_n = min(n, 20_000)
    ref = positions if n == ref_n else positions[rng.choice(n, size=ref_n, replace=False)]
    ref = ref.astype(np.float32)
    d2 = (queries**2).sum(1)[:, None] + (ref**2).sum(1)[None, :] - 2.0 * queries @ ref.T
    d2[d2 < 1e-16] = np.inf  # the query itself (and exact duplicates)
    nn = np.sqrt(np.maximum(d2.min(1), 0.0))
    nn = nn[np.isfinite(nn)]
    if len(nn) == 0:
        return None
    return float(np.median(nn)) * (ref_n / n) ** (1.0 / 3.0)


def _default_point_size(positions: np.ndarray, px_per_m: float, dpi: float) -> float:
    spacing = _estimate_spacing(positions)
    diameter_px = 4.0 if spacing is None else float(np.clip(1.05 * spacing * px_per_m, 1.5, 14.0))
    return (diameter_px * 72.0 / dpi) ** 2


def _set_paths(coll: PathCollection, paths: list, colors: np.ndarray, *, edge: bool = False) -> None:
    coll.set_visible(bool(paths))
    coll.set_paths(paths)
    if paths:
        if edge:
            coll.set_edgecolor(colors)
        else:
            coll.set_facecolor(colors)


class _PanelRenderer:
    """The artists of one panel and the per-frame update that fills them."""

    def __init__(self, ax, objects: Sequence[RenderObject], n_slabs: int) -> None:
        self.ax = ax
        self.key = tuple(id(o) for o in objects) + (n_slabs,)
        self.scene = _scene(objects)
        self.n_slabs = n_slabs
        self.point_size: float | None = None
        ax.set_axis_off()
        ax.set_autoscale_on(False)
        self.artists = []
        self.floor = PolyCollection([], facecolors=[_FLOOR_COLOR], edgecolors="none", zorder=0.1)
        self.floor_grid = PathCollection([], facecolors="none", edgecolors=[_FLOOR_GRID_COLOR], linewidths=0.6, zorder=0.2)
        for a in (self.floor, self.floor_grid):
            ax.add_collection(a, autolim=False)
            self.artists.append(a)
        self.layers = []
        for k in range(n_slabs):
            z = 1.0 + 4.0 * k
            back = PathCollection([], edgecolors="none", linewidths=0.0, zorder=z)
            parts = ax.scatter(np.empty(0), np.empty(0), s=1.0, marker="o", linewidths=0.0, edgecolors="none", zorder=z + 1)
            front = PathCollection([], edgecolors="none", linewidths=0.0, zorder=z + 2)
            edges = PathCollection([], facecolors="none", linewidths=0.7, zorder=z + 3)
            for a in (back, front, edges):
                ax.add_collection(a, autolim=False)
            self.layers.append((back, parts, front, edges))
            self.artists += [back, parts, front, edges]
        self.title = ax.text(0.5, 1.0 - 0.5 * _HEADER_FRAC, "", transform=ax.transAxes, ha="center", va="center",
                             fontsize=11, color=(0.15, 0.15, 0.15), zorder=1e6)
        self.artists.append(self.title)

    def remove(self) -> None:
        for a in self.artists:
            with contextlib.suppress(Exception):
                a.remove()

    def _axes_pixels(self) -> tuple[float, float, float]:
        fig = self.ax.figure
        pos = self.ax.get_position()
        return pos.width * fig.bbox.width, pos.height * fig.bbox.height, fig.dpi

    def update(
        self,
        positions: np.ndarray,
        frame_index: int,
        camera: Camera,
        title: str | None,
        particle_color,
        point_size: float | None,
    ) -> None:
        ax = self.ax
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        if len(pos):
            pos = pos[np.all(np.isfinite(pos), axis=1)]
        w_px, h_px, dpi = self._axes_pixels()
        header = _HEADER_FRAC if title else 0.0
        aspect = max(w_px, 1.0) / max(h_px * (1.0 - header), 1.0)
        if not camera.is_fitted:
            fitted = self._fit_frame(pos, frame_index, camera, aspect)
            camera = Camera(camera.azimuth_deg, camera.elevation_deg,
                            camera.center if camera.center is not None else fitted.center,
                            camera.extent if camera.extent is not None else fitted.extent)
        basis = camera.basis
        center = np.asarray(camera.center)
        extent = float(camera.extent)
        half_w, half_h = _visible_half_sizes(extent, aspect)
        ax.set_xlim(-half_w, half_w)
        ax.set_ylim(-half_h, -half_h + 2.0 * half_h / (1.0 - header))
        px_per_m = w_px / (2.0 * half_w)
        self.title.set_text(title or "")
        self._update_floor(frame_index, center, basis, extent)
        mesh = self.scene.frame(frame_index, camera, self.n_slabs)

        # ---- particles: sorted far to near, split into the depth slabs ----
        if len(pos):
            pp = (pos - center) @ basis.T
            pp = pp[np.argsort(pp[:, 2], kind="stable")]
        else:
            pp = np.zeros((0, 3))
        base = np.array(to_rgba(particle_color if particle_color is not None else DEFAULT_PARTICLE_COLOR))
        # depth shading, stable across frames (normalised by the camera extent); nearer = lighter
        t = np.clip(0.5 + pp[:, 2] / extent, 0.0, 1.0)[:, None]
        p_rgba = np.empty((len(pp), 4))
        p_rgba[:, :3] = np.clip(base[None, :3] * (0.55 + 0.55 * t) + 0.10 * t, 0.0, 1.0)
        p_rgba[:, 3] = base[3]
        cuts = _Scene.slab_cuts(camera, self.n_slabs)
        splits = np.concatenate([[0], np.searchsorted(pp[:, 2], cuts, side="right"), [len(pp)]])
        if point_size is None:
            if self.point_size is None:
                self.point_size = _default_point_size(pos, px_per_m, dpi)
            point_size = self.point_size
        for k, (back, parts, front, edges) in enumerate(self.layers):
            a, b = int(splits[k]), int(splits[k + 1])
            parts.set_visible(b > a)
            parts.set_offsets(pp[a:b, :2])
            parts.set_facecolor(p_rgba[a:b])
            parts.set_sizes([point_size])
            _set_paths(back, mesh.fill_paths[k][0], mesh.fill_colors[k][0])
            _set_paths(front, mesh.fill_paths[k][1], mesh.fill_colors[k][1])
            _set_paths(edges, mesh.edge_paths[k], mesh.edge_colors[k], edge=True)

    def _fit_frame(self, pos: np.ndarray, frame_index: int, camera: Camera, aspect: float) -> Camera:
        frame_objects = [
            RenderObject(o.name, o.vertices, o.faces, o.pose(frame_index), o.color, o.is_floor, o.opacity)
            for o in self.scene.objects
        ]
        return fit_camera(pos, frame_objects, camera.azimuth_deg, camera.elevation_deg, aspect=aspect)

    def _update_floor(self, frame_index, center, basis, extent) -> None:
        polys, grid_paths = [], []
        reach = 0.8 * extent
        for obj, cache in self.scene.floors:
            pose = obj.pose(frame_index)
            lo, hi = cache.box
            # the view centre in the floor's body frame: the plane is clipped to a square around it
            cb = quat_rotate(np.array([-pose[3], -pose[4], -pose[5], pose[6]]), center - pose[:3])
            x0, x1 = max(lo[0], cb[0] - reach), min(hi[0], cb[0] + reach)
            y0, y1 = max(lo[1], cb[1] - reach), min(hi[1], cb[1] + reach)
            if x0 >= x1 or y0 >= y1:
                continue
            z = hi[2]
            rect = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])
            polys.append(((apply(pose, rect) - center) @ basis.T)[:, :2])
            step = _nice_step(extent)
            xs = np.arange(math.ceil(x0 / step) * step, x1 + 1e-12, step)
            ys = np.arange(math.ceil(y0 / step) * step, y1 + 1e-12, step)
            seg = [np.array([[x, y0, z], [x, y1, z]]) for x in xs] + [np.array([[x0, y, z], [x1, y, z]]) for y in ys]
            if seg:
                seg = (apply(pose, np.stack(seg)) - center) @ basis.T
                codes = np.tile(np.array([_MOVETO, _LINETO], dtype=Path.code_type), len(seg))
                grid_paths.append(Path(seg[:, :, :2].reshape(-1, 2), codes))
        self.floor.set_verts(polys)
        self.floor_grid.set_paths(grid_paths)
        self.floor.set_visible(bool(polys))
        self.floor_grid.set_visible(bool(grid_paths))


def render_frame(
    ax,
    positions: np.ndarray,
    objects: Sequence[RenderObject],
    frame_index: int,
    camera: Camera | None = None,
    title: str | None = None,
    particle_color=None,
    point_size: float | None = None,
    *,
    n_slabs: int = 8,
) -> None:
    """Draw one frame into a matplotlib 2-D axes.

    Args:
        ax: a matplotlib ``Axes`` (2-D) in any figure; it is turned into a bare canvas (axis off,
            limits set for ``camera``). Calling again on the same ``ax`` with the same ``objects``
            updates the existing artists instead of adding new ones (fast for videos).
        positions: ``[N, 3]`` world-frame particle positions in metres, ``N >= 0``; non-finite rows
            are skipped.
        objects: render objects; each is drawn at its pose ``frame_index``.
        frame_index: index into the objects' poses.
        camera: view; if ``center`` or ``extent`` is unset it is fit to this frame.
        title: text at the top of the panel (space is reserved for it).
        particle_color: any matplotlib colour (default :data:`DEFAULT_PARTICLE_COLOR`).
        point_size: marker area in points² (matplotlib ``s``); default from the particles' median
            nearest-neighbour spacing on the first call for this ``ax``.
        n_slabs: depth slabs of the painter's algorithm (see the module docstring).
    """
    if camera is None:
        camera = Camera()
    if n_slabs < 1:
        raise ConfigError(f"n_slabs must be >= 1, got {n_slabs}")
    positions = np.asarray(positions)
    if positions.size == 0:
        positions = positions.reshape(0, 3)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise DataError(f"particle positions must have shape [N, 3], got {positions.shape}")
    key = tuple(id(o) for o in objects) + (n_slabs,)
    renderer = getattr(ax, "_fluidmanip_renderer", None)
    if renderer is None or renderer.key != key:
        if renderer is not None:
            renderer.remove()
        renderer = _PanelRenderer(ax, objects, n_slabs)
        ax._fluidmanip_renderer = renderer
    renderer.update(positions, frame_index, camera, title, particle_color, point_size)


# --------------------------------------------------------------------------------------------
# Writers
# --------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _atomic_path(path: str | os.PathLike, suffix: str) -> Iterator[str]:
    """Yield a temporary path next to ``path``; on success it replaces ``path``, on failure it is removed."""
    path = os.fspath(path)
    parent = os.path.dirname(os.path.abspath(path))
    os.makedirs(parent, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=parent, prefix="." + os.path.basename(path) + ".", suffix=".tmp" + suffix)
    os.close(fd)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise


def _check_panels(panels: Panels, objects: Sequence[RenderObject]) -> tuple[list[tuple[str, np.ndarray]], int]:
    if not panels:
        raise ConfigError("nothing to render: give at least one (label, trajectory) panel")
    out = []
    for item in panels:
        try:
            label, traj = item
        except (TypeError, ValueError) as exc:
            raise ConfigError("panels must be (label, trajectory [T, N, 3]) pairs") from exc
        traj = np.asarray(traj)
        if traj.ndim == 3 and traj.shape[1] == 0:
            traj = traj.reshape(traj.shape[0], 0, 3)
        if traj.ndim != 3 or traj.shape[2] != 3 or len(traj) == 0:
            raise DataError(f"panel {label!r}: trajectory must have shape [T, N, 3] with T >= 1, got {traj.shape}")
        out.append((str(label), traj))
    num_frames = len(out[0][1])
    for label, traj in out:
        if len(traj) != num_frames:
            raise DataError(f"panel {label!r} has {len(traj)} frames but panel {out[0][0]!r} has {num_frames}; "
                            "trim the trajectories to the same length")
    for obj in objects:
        if obj.num_frames != 1 and obj.num_frames < num_frames:
            raise DataError(f"render object {obj.name!r} has {obj.num_frames} poses, fewer than the {num_frames} frames to render")
    return out, num_frames


def _even(n: int) -> int:
    n = int(round(n))
    return n + (n % 2)


def _new_figure(width_px: int, height_px: int, dpi: float) -> tuple[Figure, FigureCanvasAgg]:
    # +0.01 px: Agg truncates width*dpi/dpi to int, so guard against 639.99999.
    fig = Figure(figsize=((width_px + 0.01) / dpi, (height_px + 0.01) / dpi), dpi=dpi, facecolor=_BACKGROUND)
    return fig, FigureCanvasAgg(fig)


def _shared_point_size(panels, camera: Camera, frame: int, panel_w: float, panel_h: float, dpi: float) -> float:
    """One marker size for all panels, from the first non-empty panel at ``frame``."""
    half_w, _ = _visible_half_sizes(camera.extent, panel_w / panel_h)
    px_per_m = panel_w / (2.0 * half_w)
    for _, traj in panels:
        pos = np.asarray(traj[frame], dtype=np.float64)
        pos = pos[np.all(np.isfinite(pos), axis=1)] if len(pos) else pos
        if len(pos) >= 2:
            return _default_point_size(pos, px_per_m, dpi)
    return (4.0 * 72.0 / dpi) ** 2


def render_snapshots(
    path_png: str | os.PathLike,
    panels: Panels,
    objects: Sequence[RenderObject],
    frames: Sequence[int],
    camera: Camera | None = None,
    *,
    panel_size: tuple[int, int] = (400, 320),
    dpi: float = 100.0,
    dt: float | None = None,
    particle_color=None,
    point_size: float | None = None,
) -> str:
    """Write a PNG grid: one row per panel (e.g. "ground truth", "learned"), one column per frame.

    Args:
        path_png: output file (parent directories are created; written atomically).
        panels: ``(label, positions [T, N, 3])`` pairs, world frame, metres, same ``T`` for all.
        objects: render objects with ``T`` poses (or one, static).
        frames: frame indices (negative counts from the end), one column each; columns are titled
            "frame i" (plus the time if ``dt``, seconds per frame, is given) and rows carry the label.
        camera: shared view; default (or unset center/extent) is fit to all panels and objects over
            the chosen frames.
        panel_size: ``(width, height)`` pixels per cell; the image is exactly
            ``len(frames) * width`` by ``len(panels) * height`` pixels.

    Returns the path written.
    """
    panels, num_frames = _check_panels(panels, objects)
    if not frames:
        raise ConfigError("render_snapshots: give at least one frame index")
    cols = []
    for f in frames:
        f = int(f)
        if not -num_frames <= f < num_frames:
            raise ConfigError(f"frame {f} is out of range for trajectories with {num_frames} frames")
        cols.append(f % num_frames)
    pw, ph = int(panel_size[0]), int(panel_size[1])
    if pw < 16 or ph < 16:
        raise ConfigError(f"panel_size must be at least 16x16 pixels, got {panel_size}")
    aspect = pw / (ph * (1.0 - _HEADER_FRAC))
    camera = _complete_camera(camera, panels, objects, cols, aspect)
    if point_size is None:
        point_size = _shared_point_size(panels, camera, cols[0], pw, ph * (1.0 - _HEADER_FRAC), dpi)
    nrows, ncols = len(panels), len(cols)
    fig, canvas = _new_figure(ncols * pw, nrows * ph, dpi)
    for c, f in enumerate(cols):  # column-major: the rows of a column share the mesh work
        for r, (label, traj) in enumerate(panels):
            ax = fig.add_axes((c / ncols, 1.0 - (r + 1) / nrows, 1.0 / ncols, 1.0 / nrows))
            title = f"frame {f}" if dt is None else f"frame {f}  (t = {f * dt:.2f} s)"
            render_frame(ax, traj[f], objects, f, camera, title=title, particle_color=particle_color, point_size=point_size)
            if c == 0:
                ax.text(0.02, 1.0 - 0.5 * _HEADER_FRAC, label, transform=ax.transAxes, ha="left", va="center",
                        fontsize=11, fontweight="bold", color=(0.1, 0.1, 0.1))
    with _atomic_path(path_png, ".png") as tmp:
        fig.savefig(tmp, format="png", dpi=dpi, facecolor=_BACKGROUND)
    return os.fspath(path_png)


def _complete_camera(camera: Camera | None, panels, objects, frames, aspect: float) -> Camera:
    camera = camera or Camera()
    if camera.is_fitted:
        return camera
    fitted = fit_camera([t for _, t in panels], objects, camera.azimuth_deg, camera.elevation_deg,
                        frames=frames, aspect=aspect)
    return Camera(camera.azimuth_deg, camera.elevation_deg,
                  camera.center if camera.center is not None else fitted.center,
                  camera.extent if camera.extent is not None else fitted.extent)


def render_video(
    path_mp4: str | os.PathLike,
    panels: Panels,
    objects: Sequence[RenderObject],
    fps: float = 30,
    stride: int = 1,
    camera: Camera | None = None,
    progress: bool = True,
    *,
    panel_size: tuple[int, int] = (640, 480),
    dpi: float = 100.0,
    dt: float | None = None,
    particle_color=None,
    point_size: float | None = None,
    crf: int = 20,
    preset: str = "veryfast",
) -> str:
    """Write an H.264 mp4 with the panels side by side, one video frame per ``stride`` frames.

    Args:
        path_mp4: output file (parent directories are created; written atomically: a failure
            leaves no partial file and keeps any previous file).
        panels: ``(label, positions [T, N, 3])`` pairs, world frame, metres, same ``T`` for all.
        objects: render objects with ``T`` poses (or one, static).
        fps: frames per second of the video.
        stride: render frames ``0, stride, 2 stride, ...``.
        camera: shared view; default (or unset center/extent) is fit to all panels and objects
            over all frames, so the view does not move.
        progress: show a tqdm progress bar.
        panel_size: ``(width, height)`` pixels per panel, rounded up to even numbers; the video is
            ``len(panels) * width`` by ``height`` (libx264, yuv420p).
        dt: seconds per trajectory frame; if given the title shows the time.
        crf, preset: libx264 quality (lower crf = better) and speed preset.

    Returns the path written.
    """
    import imageio.v2 as imageio
    from tqdm.auto import tqdm

    panels, num_frames = _check_panels(panels, objects)
    if not (fps > 0 and math.isfinite(fps)):
        raise ConfigError(f"fps must be positive, got {fps}")
    if int(stride) != stride or stride < 1:
        raise ConfigError(f"stride must be a positive integer, got {stride}")
    pw, ph = _even(panel_size[0]), _even(panel_size[1])
    if pw < 16 or ph < 16:
        raise ConfigError(f"panel_size must be at least 16x16 pixels, got {panel_size}")
    aspect = pw / (ph * (1.0 - _HEADER_FRAC))
    camera = _complete_camera(camera, panels, objects, None, aspect)
    if point_size is None:
        point_size = _shared_point_size(panels, camera, 0, pw, ph * (1.0 - _HEADER_FRAC), dpi)
    n = len(panels)
    width, height = n * pw, ph
    fig, canvas = _new_figure(width, height, dpi)
    axes = [fig.add_axes((i / n, 0.0, 1.0 / n, 1.0)) for i in range(n)]
    frame_ids = list(range(0, num_frames, int(stride)))
    with _atomic_path(path_mp4, ".mp4") as tmp:
        writer = imageio.get_writer(
            tmp, format="FFMPEG", mode="I", fps=float(fps), codec="libx264", pixelformat="yuv420p",
            quality=None, macro_block_size=2, ffmpeg_log_level="error",
            output_params=["-crf", str(int(crf)), "-preset", str(preset), "-movflags", "+faststart"],
        )
        sink = _BackgroundWriter(writer)
        try:
            bar = tqdm(total=len(frame_ids), desc=f"render {os.path.basename(os.fspath(path_mp4))}",
                       unit="frame", disable=not progress, leave=False)
            with bar:
                for f in frame_ids:
                    for ax, (label, traj) in zip(axes, panels):
                        suffix = f"frame {f}" if dt is None else f"t = {f * dt:.2f} s"
                        render_frame(ax, traj[f], objects, f, camera, title=f"{label}    {suffix}",
                                     particle_color=particle_color, point_size=point_size)
                    canvas.draw()
                    img = np.array(canvas.buffer_rgba())  # a copy: the canvas is redrawn while it is written
                    if img.shape[0] != height or img.shape[1] != width:  # never expected; keeps ffmpeg happy
                        img = _fit_image(img, height, width)
                    sink.append(img)
                    bar.update(1)
        finally:
            sink.close()
    return os.fspath(path_mp4)


class _BackgroundWriter:
    """Feeds frames to an imageio writer from a worker thread, so that piping one frame to ffmpeg
    overlaps with drawing the next. Errors of the writer are re-raised by :meth:`append`/:meth:`close`."""

    def __init__(self, writer, depth: int = 3) -> None:
        self.writer = writer
        self.queue: queue.Queue = queue.Queue(maxsize=depth)
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name="fluidmanip-video-writer", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while True:
            frame = self.queue.get()
            if frame is None:
                return
            if self.error is None:
                try:
                    self.writer.append_data(frame)
                except BaseException as exc:  # reported to the main thread
                    self.error = exc

    def append(self, frame: np.ndarray) -> None:
        if self.error is not None:
            raise self.error
        self.queue.put(frame)

    def close(self) -> None:
        self.queue.put(None)
        self.thread.join()
        try:
            self.writer.close()
        finally:
            if self.error is not None:
                raise self.error


def _fit_image(img: np.ndarray, height: int, width: int) -> np.ndarray:
    out = np.full((height, width, img.shape[2]), 255, dtype=img.dtype)
    h, w = min(height, img.shape[0]), min(width, img.shape[1])
    out[:h, :w] = img[:h, :w]
    return out


def plot_curves(
    path_png: str | os.PathLike,
    curves: dict[str, np.ndarray],
    bands: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
    xlabel: str = "step",
    ylabel: str = "",
    title: str | None = None,
    *,
    x: np.ndarray | None = None,
    logy: bool = False,
    figsize: tuple[float, float] = (6.4, 4.0),
    dpi: float = 150.0,
) -> str:
    """Write a line plot of ``curves`` (name -> ``[T]`` values) to a PNG.

    Args:
        bands: optional name -> ``(lo [T], hi [T])`` shaded in the colour of the curve of the same
            name (e.g. a min-max or a confidence band over rollouts); names without a curve get
            their own colour and legend entry.
        x: shared ``[T]`` x values (default ``0 .. T-1`` per curve).
        logy: logarithmic y axis.

    Non-finite values leave gaps. Returns the path written.
    """
    if not curves and not bands:
        raise ConfigError("plot_curves: nothing to plot")
    bands = bands or {}
    fig, _ = _new_figure(round(figsize[0] * dpi), round(figsize[1] * dpi), dpi)
    ax = fig.add_subplot(1, 1, 1)
    colors = {}
    for i, (name, y) in enumerate(curves.items()):
        y = np.asarray(y, dtype=np.float64).reshape(-1)
        xs = np.arange(len(y)) if x is None else np.asarray(x, dtype=np.float64).reshape(-1)
        if len(xs) != len(y):
            raise DataError(f"plot_curves: curve {name!r} has {len(y)} values but x has {len(xs)}")
        (line,) = ax.plot(xs, y, label=str(name), lw=1.8, color=f"C{i % 10}")
        colors[name] = line.get_color()
    extra = len(curves)
    for name, band in bands.items():
        try:
            lo, hi = band
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"plot_curves: band {name!r} must be a (lo, hi) pair") from exc
        lo = np.asarray(lo, dtype=np.float64).reshape(-1)
        hi = np.asarray(hi, dtype=np.float64).reshape(-1)
        if lo.shape != hi.shape:
            raise DataError(f"plot_curves: band {name!r} has lo of {lo.shape} and hi of {hi.shape}")
        xs = np.arange(len(lo)) if x is None else np.asarray(x, dtype=np.float64).reshape(-1)
        if len(xs) != len(lo):
            raise DataError(f"plot_curves: band {name!r} has {len(lo)} values but x has {len(xs)}")
        if name in colors:
            ax.fill_between(xs, lo, hi, color=colors[name], alpha=0.22, lw=0)
        else:
            ax.fill_between(xs, lo, hi, color=f"C{extra % 10}", alpha=0.22, lw=0, label=str(name))
            extra += 1
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(frameon=False)
    fig.tight_layout()
    with _atomic_path(path_png, ".png") as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return os.fspath(path_png)
