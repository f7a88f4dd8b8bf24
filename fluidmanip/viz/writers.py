"""Image, video and plot writers: snapshot grids, side-by-side videos and line plots.

All writers create parent directories and write atomically (:func:`fluidmanip.atomic.atomic_file`): a
temporary file in the destination directory replaces the destination only once it is complete.
"""

from __future__ import annotations

import math
import os
import queue
import threading
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from fluidmanip.atomic import atomic_file
from fluidmanip.errors import ConfigError, DataError
from fluidmanip.viz.camera import Camera, visible_half_sizes, fit_camera
from fluidmanip.viz.objects import RenderObject
from fluidmanip.viz.panel import HEADER_FRAC, default_point_size, render_frame

__all__ = ["render_snapshots", "render_video", "plot_curves"]

_BACKGROUND = (1.0, 1.0, 1.0)

Panels = Sequence[tuple[str, np.ndarray]]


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
    half_w, _ = visible_half_sizes(camera.extent, panel_w / panel_h)
    px_per_m = panel_w / (2.0 * half_w)
    for _, traj in panels:
        pos = np.asarray(traj[frame], dtype=np.float64)
        pos = pos[np.all(np.isfinite(pos), axis=1)] if len(pos) else pos
        if len(pos) >= 2:
            return default_point_size(pos, px_per_m, dpi)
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
    aspect = pw / (ph * (1.0 - HEADER_FRAC))
    camera = _complete_camera(camera, panels, objects, cols, aspect)
    if point_size is None:
        point_size = _shared_point_size(panels, camera, cols[0], pw, ph * (1.0 - HEADER_FRAC), dpi)
    nrows, ncols = len(panels), len(cols)
    fig, canvas = _new_figure(ncols * pw, nrows * ph, dpi)
    for c, f in enumerate(cols):  # column-major: the rows of a column share the mesh work
        for r, (label, traj) in enumerate(panels):
            ax = fig.add_axes((c / ncols, 1.0 - (r + 1) / nrows, 1.0 / ncols, 1.0 / nrows))
            title = f"frame {f}" if dt is None else f"frame {f}  (t = {f * dt:.2f} s)"
            render_frame(ax, traj[f], objects, f, camera, title=title, particle_color=particle_color, point_size=point_size)
            if c == 0:
                ax.text(0.02, 1.0 - 0.5 * HEADER_FRAC, label, transform=ax.transAxes, ha="left", va="center",
                        fontsize=11, fontweight="bold", color=(0.1, 0.1, 0.1))
    with atomic_file(path_png, ".png") as tmp:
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
    aspect = pw / (ph * (1.0 - HEADER_FRAC))
    camera = _complete_camera(camera, panels, objects, None, aspect)
    if point_size is None:
        point_size = _shared_point_size(panels, camera, 0, pw, ph * (1.0 - HEADER_FRAC), dpi)
    n = len(panels)
    width, height = n * pw, ph
    fig, canvas = _new_figure(width, height, dpi)
    axes = [fig.add_axes((i / n, 0.0, 1.0 / n, 1.0)) for i in range(n)]
    frame_ids = list(range(0, num_frames, int(stride)))
    with atomic_file(path_mp4, ".mp4") as tmp:
        writer = imageio.get_writer(
            os.fspath(tmp), format="FFMPEG", mode="I", fps=float(fps), codec="libx264", pixelformat="yuv420p",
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
    with atomic_file(path_png, ".png") as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return os.fspath(path_png)
