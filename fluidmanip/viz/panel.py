"""The per-axes panel renderer and :func:`render_frame`.

Everything draws with matplotlib's Agg backend only (no OpenGL, no display, no pyplot state):
meshes become translucent flat-shaded polygons (:mod:`fluidmanip.viz.painter`) and particles a
depth-shaded 2-D scatter, split into the painter's depth slabs. Artists are created once per
axes and updated per frame.

Objects flagged ``is_floor`` are not drawn as meshes: their top face is drawn as a plane with a
grid, clipped to the neighbourhood of the view, under everything else.
"""

from __future__ import annotations

import contextlib
import math
from typing import Sequence

import numpy as np
from matplotlib.collections import PathCollection, PolyCollection
from matplotlib.colors import to_rgba
from matplotlib.path import Path

from fluidmanip.errors import ConfigError, DataError
from fluidmanip.geometry.pose import apply, quat_rotate
from fluidmanip.viz.camera import Camera, visible_half_sizes, fit_camera
from fluidmanip.viz.objects import RenderObject
from fluidmanip.viz.painter import LINETO, MOVETO, PaintedScene, painted_scene

__all__ = ["render_frame", "DEFAULT_PARTICLE_COLOR"]

DEFAULT_PARTICLE_COLOR = (0.12, 0.42, 0.88)
"""Water blue used for particles when no colour is given."""

_FLOOR_COLOR = (0.90, 0.90, 0.88)
_FLOOR_GRID_COLOR = (0.74, 0.74, 0.72)
HEADER_FRAC = 0.09  # fraction of a panel's height kept free for its title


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


def default_point_size(positions: np.ndarray, px_per_m: float, dpi: float) -> float:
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
        self.scene = painted_scene(objects)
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
        self.title = ax.text(0.5, 1.0 - 0.5 * HEADER_FRAC, "", transform=ax.transAxes, ha="center", va="center",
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
        header = HEADER_FRAC if title else 0.0
        aspect = max(w_px, 1.0) / max(h_px * (1.0 - header), 1.0)
        if not camera.is_fitted:
            fitted = self._fit_frame(pos, frame_index, camera, aspect)
            camera = Camera(camera.azimuth_deg, camera.elevation_deg,
                            camera.center if camera.center is not None else fitted.center,
                            camera.extent if camera.extent is not None else fitted.extent)
        basis = camera.basis
        center = np.asarray(camera.center)
        extent = float(camera.extent)
        half_w, half_h = visible_half_sizes(extent, aspect)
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
        cuts = PaintedScene.slab_cuts(camera, self.n_slabs)
        splits = np.concatenate([[0], np.searchsorted(pp[:, 2], cuts, side="right"), [len(pp)]])
        if point_size is None:
            if self.point_size is None:
                self.point_size = default_point_size(pos, px_per_m, dpi)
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
                codes = np.tile(np.array([MOVETO, LINETO], dtype=Path.code_type), len(seg))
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
        n_slabs: depth slabs of the painter's algorithm (see :mod:`fluidmanip.viz.painter`).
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
