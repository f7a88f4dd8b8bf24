"""The evaluation suite's figures: Figure 9 (step-wise Chamfer curves) from its summary, and the snapshot
grids and videos of one test episode (ground truth | every model) from its rollout files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fluidmanip.atomic import atomic_file
from fluidmanip.data.episodes import attr_text
from fluidmanip.graph.build import HISTORY  # frames 0..H of every rollout are ground truth
from fluidmanip.reports import comparison
from fluidmanip.reports.suite_tables import kinds, ordered


def figure9(summary: dict, sets: list[str], path: Path) -> Path:
    """Step-wise Chamfer curves per set (one panel each), one line per model, median ± MAD bands."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cols = min(3, len(sets))
    rows = int(np.ceil(len(sets) / cols))
    fig = Figure(figsize=(4.2 * cols, 3.2 * rows), dpi=130)
    FigureCanvasAgg(fig)
    k = kinds(summary)
    styles = {comparison.TRIVIAL: "--", comparison.FLOOR: ":"}  # references drawn thin and dashed (trivial) or dotted (floor), no band
    for i, name in enumerate(sets):
        ax = fig.add_subplot(rows, cols, i + 1)
        for model in ordered(summary):
            if name not in summary[model]:
                continue
            s = summary[model][name]
            t = np.arange(len(s["curve_mean"]))
            med, mad = np.array(s["curve_median"]), np.array(s["curve_mad"])
            ref = k[model] in styles
            (line,) = ax.plot(t[HISTORY + 1:], np.array(s["curve_mean"])[HISTORY + 1:], label=model, lw=1.0 if ref else 1.4,
                              ls=styles.get(k[model], "-"))
            if not ref:
                ax.fill_between(t[HISTORY + 1:], np.maximum(med - mad, 0)[HISTORY + 1:], (med + mad)[HISTORY + 1:],
                                color=line.get_color(), alpha=0.2, lw=0)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("frame")
        ax.set_ylabel("Chamfer (mm)")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_file(path, ".png") as tmp:
        fig.savefig(tmp)
    return path


def _panels(rollouts: dict[tuple[str, str], Path], name: str, episode: int):
    """``(panels, objects)`` of one episode of set ``name``: ground truth first, then every model."""
    import h5py

    from fluidmanip.viz.render import RenderObject

    panels, objects = [], None
    for (model, set_name), rpath in rollouts.items():
        if set_name != name:
            continue
        with h5py.File(rpath, "r") as f:
            key = sorted(f["episodes"])[episode]
            g = f["episodes"][key]
            if objects is None:
                panels.append(("ground truth", g["positions"][()]))
                objects = []
                for k, (obj_name, mesh) in enumerate(zip(g.attrs["object_names"], g.attrs["object_meshes"])):
                    mesh = attr_text(mesh)
                    objects.append(RenderObject(name=str(obj_name), vertices=f["meshes"][mesh]["vertices"][()],
                                                faces=f["meshes"][mesh]["faces"][()], poses=g["poses"][()][:, k],
                                                is_floor=bool(g.attrs["object_plane"][k])))
            panels.append((model, g["predicted"][()]))
    return panels, objects


def snapshots(rollouts: dict[tuple[str, str], Path], name: str, path: Path, episode: int = 0,
              frames: list[int] | None = None) -> Path | None:
    """Ground truth and every model's rollout of one episode of set ``name``, side by side at ``frames``
    (default: five frames evenly from the first predicted one to the last)."""
    from fluidmanip.viz.render import render_snapshots

    panels, objects = _panels(rollouts, name, episode)
    if objects is None:
        return None
    count = len(panels[0][1])
    frames = frames or sorted({int(x) for x in np.linspace(HISTORY, count - 1, 5)})
    render_snapshots(path, panels, objects, [f for f in frames if 0 <= f < count])
    return path


def video(rollouts: dict[tuple[str, str], Path], name: str, path: Path, episode: int = 0) -> Path | None:
    """mp4 of one episode of set ``name``: ground truth | every model, side by side."""
    from fluidmanip.viz.render import render_video

    panels, objects = _panels(rollouts, name, episode)
    if objects is None:
        return None
    render_video(path, panels, objects, stride=2, progress=False, panel_size=(480, 360))
    return path


