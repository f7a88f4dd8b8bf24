"""Fill level of a cup: the fraction of its cavity occupied by liquid particles.

A particle counts as in the cup when, in the cup's own frame, it lies outside the solid, is
enclosed by it (rays along +-x, +-y and -z of the body all hit the cup) and is below the rim: the
cavity is a property of the cup's shape, whatever its pose. Each particle stands for one
lattice cell of volume ``spacing^3``; the cavity volume is measured once by counting enclosed cells
of a fine grid, so ``fill = count * spacing^3 / cavity``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from fluidmanip.geometry import pose as pose_math
from fluidmanip.geometry.query import BodyMesh
from fluidmanip.scenes.seeding import classify_points, lattice


def in_cup(body: BodyMesh, pose: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """``[N]`` bool: particles inside the cup's cavity, below its rim (the body's top in its own frame)."""
    local = pose_math.apply_inverse(pose, positions)
    clear, enclosed = classify_points(body, pose_math.IDENTITY, local, 0.0)
    below_rim = local[:, 2] <= float(body.vertices[:, 2].max())
    return clear & enclosed & below_rim


def cavity_volume(body: BodyMesh, pitch: float = 0.002) -> float:
    """Volume (m^3) of the open cavity of an upright cup (identity pose), by counting enclosed grid cells."""
    return _cavity_volume(id(body), body, pitch)


@lru_cache(maxsize=32)
def _cavity_volume(_key, body: BodyMesh, pitch: float) -> float:
    v = body.vertices
    pts = lattice(v.min(0), v.max(0), pitch)
    return float(in_cup(body, pose_math.IDENTITY, pts).sum()) * pitch**3


def fill_fraction(body: BodyMesh, pose: np.ndarray, positions: np.ndarray, spacing: float, cavity: float | None = None) -> float:
    """Fraction of the cup's cavity occupied by particles (each ``spacing^3``)."""
    cavity = cavity if cavity is not None else cavity_volume(body)
    return float(in_cup(body, pose, positions).sum()) * spacing**3 / cavity
