"""The scene description of the renderer: a rigid triangle mesh and its world pose per frame.

Frames and units: mesh vertices are body-frame, in metres, and placed in the world by per-frame
poses (``[px, py, pz, qx, qy, qz, qw]``, see :mod:`fluidmanip.geometry.pose`). The world is z-up.

A :class:`RenderObject` validates and copies its arrays on construction and makes them read-only.
It compares and hashes by identity (``eq=False``): the renderer's per-object and per-scene caches
(:mod:`fluidmanip.viz.meshprep`, :mod:`fluidmanip.viz.painter`) key on the object's identity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.colors import to_rgba

from fluidmanip.errors import ConfigError, DataError, MeshError
from fluidmanip.geometry.pose import apply, quat_normalize

__all__ = ["RenderObject"]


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
