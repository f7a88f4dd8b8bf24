"""The renderer's orthographic camera, its projection basis, and fitting a view to a scene.

An orthographic camera projects the world (z-up, metres) to 2-D screen coordinates plus a depth
(larger is nearer the eye). :func:`fit_camera` frames every particle and every non-floor object;
objects flagged ``is_floor`` are left out of camera fitting (the floor box is much larger than
the scene).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from fluidmanip.errors import ConfigError, DataError
from fluidmanip.geometry.pose import apply
from fluidmanip.viz.objects import RenderObject

__all__ = ["Camera", "fit_camera"]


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


def visible_half_sizes(extent: float, aspect: float) -> tuple[float, float]:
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
