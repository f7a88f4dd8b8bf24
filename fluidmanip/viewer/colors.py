"""Particle colours for the viewer: speed through a colour map, or one colour per source.

:func:`speed_colors` maps speeds ``[N]`` (m/s) linearly onto matplotlib's ``viridis`` (dark violet
at rest, yellow at ``vmax`` and above) as ``uint8`` RGB ``[N, 3]``, through the 256-entry table
:data:`SPEED_LUT`. viridis is perceptually uniform and readable by colour-blind viewers, and none of its entries is grey, so drawn particles can be told
from meshes and the page's background (the browser test relies on that). :data:`TRUTH_RGB` and
:data:`PREDICTION_RGB` colour the two trajectories in ``source`` colouring.
"""

from __future__ import annotations

import numpy as np
from matplotlib import colormaps

SPEED_LUT = np.round(colormaps["viridis"](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)  # [256, 3]
TRUTH_RGB = (31, 119, 180)  # blue
PREDICTION_RGB = (255, 127, 14)  # orange


def speed_colors(speed: np.ndarray, vmax: float) -> np.ndarray:
    """``uint8 [N, 3]`` colours of speeds ``[N]`` (m/s) on viridis over ``[0, vmax]`` (clipped)."""
    scale = (len(SPEED_LUT) - 1) / max(float(vmax), 1e-9)
    idx = np.clip(np.asarray(speed, np.float64) * scale, 0, len(SPEED_LUT) - 1).astype(np.int64)
    return SPEED_LUT[idx]


def default_vmax(speeds: list[np.ndarray]) -> float:
    """A colour-scale top (m/s): the 99th percentile of the sampled speeds, at least 1 cm/s."""
    s = np.concatenate([np.asarray(x, np.float64).ravel() for x in speeds]) if speeds else np.zeros(1)
    return max(float(np.percentile(s, 99)) if s.size else 0.0, 0.01)


def colorbar_html(vmax: float) -> str:
    """A horizontal viridis bar labelled 0 .. ``vmax`` m/s, for the GUI panel."""
    stops = ", ".join(f"rgb({r},{g},{b}) {100 * i / 8:.0f}%" for i, (r, g, b) in
                      enumerate(SPEED_LUT[np.linspace(0, 255, 9).astype(int)]))
    return (f'<div style="font-size:0.75em;padding:0 0.5em">'
            f'<div style="height:0.8em;border-radius:3px;background:linear-gradient(to right, {stops})"></div>'
            f'<div style="display:flex;justify-content:space-between"><span>0</span>'
            f'<span>speed (m/s)</span><span>{vmax:.2g}</span></div></div>')
