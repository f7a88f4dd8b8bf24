"""The viewer for real: a running server, the page in headless Chromium, and what its screenshots show.

Skipped where no Chromium (Debian's ``chromium``) or no playwright is installed; ``.ci/run``
installs Chromium so CI runs it. One browser page is shared by the tests of this module (starting
Chromium and WebGL in software takes seconds); each test sets the state it looks at.
"""

import numpy as np
import pytest

from exchange_fixtures import write_rollout
from fluidmanip.viewer.browser import browser_unavailable, headless_page, particle_mask, scene_region, wait_for
from fluidmanip.viewer.serve import running_viewer

WHY = browser_unavailable()
# Starting Chromium and software WebGL takes about a minute on two cores: outside the fast loop.
pytestmark = [pytest.mark.skipif(WHY is not None, reason=f"viewer browser test needs headless Chromium: {WHY}"),
              pytest.mark.slow]

DRAWN = 2e-3  # share of the scene region's pixels: a 5x5x5 block of particles covers about 2 % of it
TIMEOUT_S = 180.0  # a bound, not a measurement: software WebGL on a loaded 2-core machine is slow to start


@pytest.fixture(scope="module")
def viewer(tmp_path_factory):
    path = write_rollout(tmp_path_factory.mktemp("view") / "r.h5", episodes=1, frames=30, side=6)
    with running_viewer(path, port=0) as (app, url), headless_page(url, 960, 600, timeout_s=TIMEOUT_S) as page:
        img, drawn = wait_for(page, lambda im: particle_mask(scene_region(im)).mean() > DRAWN, TIMEOUT_S)
        assert drawn, "no particles appeared in the page"
        yield app, page


def _show(viewer, frame=None, layout=None, shows=None, timeout_s=60.0):
    """Set the viewer's state from the server and wait until the page shows it, drawn and still.

    ``shows(scene image) -> bool`` is what the finished picture must satisfy (default: some
    particles); it and the stillness both guard against a screenshot of a half-drawn scene.
    """
    app, page = viewer
    if layout is not None:
        app.layout.value = layout
    if frame is not None:
        app.slider.value = frame
    shows = shows or (lambda im: particle_mask(im).mean() > DRAWN)
    img, ok = wait_for(page, lambda im: shows(scene_region(im)), timeout_s, stable=True)
    assert ok, f"the page did not settle on frame={frame} layout={layout!r} within {timeout_s:.0f} s"
    return scene_region(img)


def test_particles_are_drawn_in_speed_colours(viewer):
    img = _show(viewer, frame=3, layout="side by side")
    mask = particle_mask(img)
    assert mask.mean() > DRAWN
    # the background stays the page's white where nothing is drawn
    assert (img[~mask].min(axis=-1) > 240).mean() > 0.5


def _mean_x(img):
    return np.nonzero(particle_mask(img))[1].mean()


def test_moving_the_slider_changes_the_picture(viewer):
    app, page = viewer
    img0 = _show(viewer, frame=0, layout="ground truth only")
    slider = page.get_by_role("slider").first  # the frame slider comes first in the panel
    slider.focus()
    page.keyboard.press("End")
    # the block drifts along +x, which the camera (looking along +y) shows as rightwards
    x0 = _mean_x(img0)
    moved = lambda im: particle_mask(im).mean() > DRAWN and _mean_x(im) > x0 + 5
    img1, ok = wait_for(page, lambda im: moved(scene_region(im)), 60.0, stable=True)
    assert ok, f"the particles did not move right: mean x {x0:.1f} -> {_mean_x(scene_region(img1)):.1f} px"
    assert app.frame == app.frames - 1


def test_overlay_shows_truth_and_prediction_in_their_colours(viewer):
    from fluidmanip.viewer.colors import PREDICTION_RGB, TRUTH_RGB

    def both_colours(im):
        px = im.reshape(-1, 3).astype(float)
        return all((np.linalg.norm(px - rgb, axis=1) < 24).mean() > 5e-4 for rgb in (TRUTH_RGB, PREDICTION_RGB))

    _show(viewer, frame=29, layout="overlay", shows=both_colours)
    assert viewer[0].coloring.value == "source"
