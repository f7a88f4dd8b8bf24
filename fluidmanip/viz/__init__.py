"""Visualisation: matplotlib-Agg rendering of particle trajectories with moving meshes."""

from fluidmanip.viz.render import (
    DEFAULT_PARTICLE_COLOR,
    Camera,
    RenderObject,
    fit_camera,
    plot_curves,
    render_frame,
    render_snapshots,
    render_video,
)

__all__ = [
    "DEFAULT_PARTICLE_COLOR",
    "Camera",
    "RenderObject",
    "fit_camera",
    "plot_curves",
    "render_frame",
    "render_snapshots",
    "render_video",
]
