"""Fast, dependency-light rendering of particle trajectories with moving rigid meshes.

Everything here draws with matplotlib's Agg backend only (no OpenGL, no display, no pyplot state):
an orthographic camera projects the world to 2-D, meshes become translucent flat-shaded polygons
and particles a depth-shaded 2-D scatter. It is meant for README pictures, demo videos (ground
truth | learned side by side) and paper-style snapshot grids, not for photorealism.

Frames and units: positions and mesh vertices are in metres; particle positions are world-frame,
mesh vertices are body-frame and placed in the world by per-frame poses
(``[px, py, pz, qx, qy, qz, qw]``, see :mod:`fluidmanip.geometry.pose`). The world is z-up.

This module is the public entry point; the implementation is split by concept:

- :mod:`fluidmanip.viz.objects`: :class:`RenderObject`, the scene description;
- :mod:`fluidmanip.viz.camera`: :class:`Camera` and :func:`fit_camera`;
- :mod:`fluidmanip.viz.meshprep`: per-object mesh welding, refinement and feature edges;
- :mod:`fluidmanip.viz.painter`: the depth-slab painter's algorithm and outline paths;
- :mod:`fluidmanip.viz.panel`: the per-axes renderer and :func:`render_frame`;
- :mod:`fluidmanip.viz.writers`: :func:`render_snapshots`, :func:`render_video`, :func:`plot_curves`.
"""

from __future__ import annotations

from fluidmanip.viz.camera import Camera, fit_camera
from fluidmanip.viz.objects import RenderObject
from fluidmanip.viz.panel import DEFAULT_PARTICLE_COLOR, render_frame
from fluidmanip.viz.writers import plot_curves, render_snapshots, render_video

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
