"""``fluidmanip view``: open the files, start the viser server, serve until Ctrl-C (or take a screenshot).

``serve(FILE)`` shows an episode file's ground truth; a rollout file as FILE shows its truth and
predictions; ``rollout=R`` adds R's predictions to FILE's episodes of the same names. The server
listens on ``host:port`` (127.0.0.1 by default: this machine only; port 0 picks a free one, and a
port in use moves to the next free one, which is printed). With ``screenshot=PNG`` the page is
loaded in headless Chromium (:mod:`fluidmanip.viewer.browser`), the PNG is written once particles
are on screen, and the server stops.
"""

from __future__ import annotations

import contextlib
import io
import threading
from pathlib import Path

import viser
from PIL import Image

from fluidmanip.atomic import atomic_file
from fluidmanip.data.trajectories import TrajectoryFile
from fluidmanip.errors import FluidmanipError
from fluidmanip.viewer.app import ViewerApp
from fluidmanip.viewer.browser import browser_unavailable, headless_page, particle_mask, scene_region, wait_for
from fluidmanip.viewer.browser import screenshot as grab


def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise FluidmanipError(f"--size must look like 1280x800, got {text!r}") from None
    if not (200 <= w <= 8000 and 200 <= h <= 8000):
        raise FluidmanipError(f"--size must be between 200x200 and 8000x8000 pixels, got {text!r}")
    return w, h


def _quiet():
    """Swallow viser's start and stop banners (printed whatever ``verbose`` says); we print our own line."""
    return contextlib.redirect_stdout(io.StringIO())


def _quietly(fn):
    with _quiet():
        fn()


@contextlib.contextmanager
def running_viewer(file: str | Path, rollout: str | Path | None = None, host: str = "127.0.0.1", port: int = 8080,
                   episode: int = 0, frame: int = 0, layout: str = "side-by-side"):
    """``(app, url)`` of a viewer serving ``file`` until the block ends."""
    if not 0 <= int(port) <= 65535:
        raise FluidmanipError(f"--port must be in 0..65535, got {port}")
    with contextlib.ExitStack() as stack:
        truth = stack.enter_context(TrajectoryFile(file))
        pred = stack.enter_context(TrajectoryFile(rollout)) if rollout is not None else None
        if pred is not None and not pred.is_rollout:
            raise FluidmanipError(f"--rollout {rollout} is an episode file; give a rollout file (`fluidmanip rollout`)")
        try:
            with _quiet():
                server = viser.ViserServer(host=host, port=int(port), verbose=False)
        except OSError as exc:
            raise FluidmanipError(f"cannot serve on {host}:{port} ({exc.strerror or exc})") from None
        stack.callback(_quietly, server.stop)
        app = ViewerApp(server, truth, pred, episode=episode, frame=frame, layout=layout)
        stack.callback(app.close)
        shown = "localhost" if host in ("127.0.0.1", "0.0.0.0", "localhost") else host
        yield app, f"http://{shown}:{server.get_port()}/"


def take_screenshot(url: str, out: Path, size: tuple[int, int], timeout_s: float = 90.0) -> Path:
    """Write a PNG of the viewer at ``url`` once particles show (an error if they never do)."""
    with headless_page(url, *size, timeout_s=timeout_s) as page:
        def drawn(img):
            region = scene_region(img)
            return particle_mask(region).mean() > 1e-3 or particle_mask(region, source_colors=True).mean() > 1e-3

        img, ok = wait_for(page, drawn, timeout_s=timeout_s)
        page.wait_for_timeout(500)  # let the GUI panel finish its layout
        img = grab(page)
    if not ok:
        raise FluidmanipError(f"no particles appeared on {url} within {timeout_s:.0f} s (WebGL unavailable?)")
    with atomic_file(out, ".png") as tmp:
        Image.fromarray(img).save(tmp, format="PNG")
    return out


def serve(file, rollout=None, host: str = "127.0.0.1", port: int = 8080, episode: int = 0, frame: int = 0,
          layout: str = "side-by-side", screenshot: Path | None = None, size: str = "1280x800") -> None:
    """Serve the viewer until interrupted, or (``screenshot``) write a PNG of it and return."""
    wh = parse_size(size)
    if screenshot is not None:
        why = browser_unavailable()
        if why:
            raise FluidmanipError(f"--screenshot needs headless Chromium: {why}")
    with running_viewer(file, rollout, host, 0 if screenshot is not None and port == 8080 else port,
                        episode, frame, layout) as (app, url):
        if screenshot is not None:
            print(take_screenshot(url, Path(screenshot), wh))
            return
        print(f"fluidmanip viewer: {url}  ({len(app.names)} episode(s); Ctrl-C stops)", flush=True)
        try:
            threading.Event().wait()
        except KeyboardInterrupt:
            print("stopped", flush=True)
