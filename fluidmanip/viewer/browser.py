"""Headless Chromium on a viewer page: screenshots as arrays, and what the particles look like in them.

Used by ``fluidmanip view --screenshot``, the viewer's browser test and its benchmark. It drives
the system's Chromium (Debian's ``chromium`` package: ``apt-get install chromium``) through
playwright's Python client; playwright's own browser downloads are never used. WebGL then runs
on Chromium's software renderer (SwiftShader), slower than a GPU but pixel-for-pixel the same
scene.

:func:`particle_mask` tells which pixels of a screenshot show particles: those within a small RGB
distance of the viridis speed colours (:data:`fluidmanip.viewer.colors.SPEED_LUT`) and not grey,
which the meshes, grids and the page's white background all are.
"""

from __future__ import annotations

import io
import os
import shutil
import time
from contextlib import contextmanager
from typing import Callable, Iterator

import numpy as np
from PIL import Image

from fluidmanip.errors import FluidmanipError
from fluidmanip.viewer.colors import PREDICTION_RGB, SPEED_LUT, TRUTH_RGB

CHROMIUM_CANDIDATES = ("chromium", "chromium-browser", "google-chrome")
# Headless, as root, on a machine without network or GPU: no sandbox, no background traffic, and
# SwiftShader for WebGL (newer Chromium asks for it explicitly).
CHROMIUM_ARGS = ("--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--no-first-run", "--disable-quic")
# viser's notice that WebGL runs in software covers part of the scene; the screenshot does not need it.
_HIDE_NOTICES = ".mantine-Notifications-root { display: none !important; }"


def find_chromium() -> str | None:
    """Path of a Chromium executable (``$FLUIDMANIP_CHROMIUM`` first), or None."""
    env = os.environ.get("FLUIDMANIP_CHROMIUM")
    if env:
        return env if os.path.exists(env) else None
    for name in CHROMIUM_CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


def browser_unavailable() -> str | None:
    """Why no headless browser can be started here (None when one can)."""
    if find_chromium() is None:
        return "no Chromium executable (apt-get install chromium, or set FLUIDMANIP_CHROMIUM)"
    try:
        import playwright.sync_api  # noqa: F401  (optional: only screenshots need it)
    except ImportError:
        return "the playwright package is missing (pip install playwright)"
    return None


@contextmanager
def headless_page(url: str, width: int = 1280, height: int = 800, timeout_s: float = 60.0) -> Iterator[object]:
    """A playwright ``Page`` showing ``url`` in headless Chromium (closed on exit)."""
    why = browser_unavailable()
    if why:
        raise FluidmanipError(f"cannot take a screenshot: {why}")
    # Local import: playwright is an optional dependency of screenshots, and slow to import.
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=find_chromium(), args=list(CHROMIUM_ARGS), headless=True)
        try:
            page = browser.new_page(viewport={"width": int(width), "height": int(height)})
            page.set_default_timeout(timeout_s * 1000.0)
            page.goto(url)
            page.add_style_tag(content=_HIDE_NOTICES)
            yield page
        finally:
            browser.close()


def screenshot(page) -> np.ndarray:
    """The page as ``uint8 [H, W, 3]`` RGB."""
    return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"))


def _palette_table(palette: np.ndarray, tolerance: float) -> np.ndarray:
    """``bool [32, 32, 32]``: whether an RGB colour quantised to 5 bits per channel is a palette
    colour (within ``tolerance`` of one, measured from the bin's centre) and not grey."""
    centres = (np.arange(32, dtype=np.float32) * 8.0 + 3.5)
    grid = np.stack(np.meshgrid(centres, centres, centres, indexing="ij"), -1).reshape(-1, 3)
    best = np.full(len(grid), np.inf, np.float32)
    for c in palette.astype(np.float32):
        best = np.minimum(best, np.linalg.norm(grid - c, axis=1))
    grey = (grid.max(1) - grid.min(1)) < 30.0
    return ((best < tolerance) & ~grey).reshape(32, 32, 32)


_TABLES: dict = {}


def particle_mask(rgb: np.ndarray, tolerance: float = 24.0, source_colors: bool = False) -> np.ndarray:
    """``bool [H, W]``: pixels showing speed-coloured (or, ``source_colors``, truth/prediction-coloured)
    particles: within ``tolerance`` (RGB distance) of a palette colour and not grey."""
    key = (source_colors, float(tolerance))
    if key not in _TABLES:
        palette = np.array([TRUTH_RGB, PREDICTION_RGB] if source_colors else SPEED_LUT, np.float32)
        _TABLES[key] = _palette_table(palette, tolerance)
    q = np.asarray(rgb, np.uint8) >> 3
    return _TABLES[key][q[..., 0], q[..., 1], q[..., 2]]


def wait_for(page, condition: Callable[[np.ndarray], bool], timeout_s: float = 60.0,
             poll_s: float = 0.3, stable: bool = False) -> tuple[np.ndarray, bool]:
    """Screenshot until ``condition(image)`` holds or ``timeout_s`` passes: ``(last image, held)``.

    ``stable`` also asks that the screenshot equal the one before it: the page has finished
    drawing (a layout change redraws the scene over several frames, and a screenshot taken in
    between shows a half-built or blank scene).
    """
    end = time.monotonic() + timeout_s
    prev = None
    while True:
        img = screenshot(page)
        if condition(img) and (not stable or (prev is not None and np.array_equal(img, prev))):
            return img, True
        if time.monotonic() > end:
            return img, False
        prev = img
        page.wait_for_timeout(poll_s * 1000.0)


def scene_region(rgb: np.ndarray) -> np.ndarray:
    """The part of a viewer screenshot left of the control panel (viser docks it on the right)."""
    return rgb[:, : int(rgb.shape[1] * 0.62)]
