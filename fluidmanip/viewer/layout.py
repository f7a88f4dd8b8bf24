"""Where things go in the viewer's world: scene extent, the prediction's offset, the camera.

Everything is world frame, metres, z-up (as the files). The extent of an episode is the box of its
frame-0 liquid and of every non-floor object's vertices at a handful of frames spread over the
episode (objects move; the liquid is only sampled at frame 0 so the box is known before any
trajectory is read). Floors are infinite half-spaces to the ground truth; the viewer draws them
as a grid of the extent's size at their pose instead of their (1.5 m) mesh.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fluidmanip.geometry.pose import apply

_POSE_SAMPLES = 12


@dataclass(frozen=True)
class Extent:
    lo: np.ndarray  # [3] m
    hi: np.ndarray  # [3] m

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (self.lo + self.hi)

    @property
    def size(self) -> np.ndarray:
        return self.hi - self.lo

    @property
    def radius(self) -> float:
        return max(0.5 * float(np.linalg.norm(self.size)), 0.05)


def episode_extent(ep, first_frame: np.ndarray) -> Extent:
    """The box of ``first_frame`` ``[N, 3]`` and of ``ep``'s non-floor objects over its frames."""
    pts = [np.asarray(first_frame, np.float64)]
    frames = np.unique(np.linspace(0, ep.frames - 1, min(_POSE_SAMPLES, ep.frames)).astype(int))
    for k, o in enumerate(ep.objects):
        if o.plane:
            continue
        v = np.asarray(ep.mesh_of(k)[0], np.float64)
        pts += [apply(ep.poses[t, k], v) for t in frames]
    p = np.concatenate(pts)
    return Extent(p.min(0), p.max(0))


def side_offset(extent: Extent, gap: float = 0.15) -> np.ndarray:
    """Shift ``[3]`` of the prediction beside the truth: along +x by the extent's width and a ``gap``
    fraction (so the two never overlap, and the default camera looks at both from -y)."""
    return np.array([(1.0 + gap) * float(extent.size[0]) + 0.02, 0.0, 0.0])


def camera_for(extent: Extent, offset: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(position [3], look_at [3])`` of a camera in front (-y) of and above the scene, seeing the
    truth and, with ``offset``, the prediction beside it. Both are moved right by a quarter of the
    scene's radius, so the scene sits left of the control panel that viser docks on the right."""
    lo, hi = extent.lo.copy(), extent.hi.copy()
    if offset is not None:
        hi = np.maximum(hi, extent.hi + offset)
        lo = np.minimum(lo, extent.lo + offset)
    center = 0.5 * (lo + hi)
    r = max(0.5 * float(np.linalg.norm(hi - lo)), 0.05)
    look = center + np.array([0.25 * r, 0.0, 0.0])
    return look + np.array([0.0, -1.25 * r, 0.55 * r]), look


def wxyz(pose: np.ndarray) -> np.ndarray:
    """viser's scalar-first quaternion ``[w, x, y, z]`` of a fluidmanip pose ``[px, py, pz, qx, qy, qz, qw]``."""
    q = np.asarray(pose, np.float64)[3:]
    return np.array([q[3], q[0], q[1], q[2]])
