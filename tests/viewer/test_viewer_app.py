"""The viewer's server side without a browser: lazy frame reading, what each frame sends, playback,
episodes, and the Chamfer curve."""

import time

import numpy as np
import pytest

from exchange_fixtures import DT, write_episodes, write_rollout
from fluidmanip.data.trajectories import TrajectoryFile
from fluidmanip.errors import DataError
from fluidmanip.evaluation.metrics import chamfer_curve
from fluidmanip.viewer.colors import SPEED_LUT, speed_colors
from fluidmanip.viewer.serve import running_viewer


def wait_until(condition, timeout_s=30.0):
    end = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > end:
            return False
        time.sleep(0.02)
    return True


def test_frame_reader_matches_the_dataset_in_any_order(tmp_path):
    path = write_episodes(tmp_path / "e.h5", episodes=1, frames=40, side=4)
    with TrajectoryFile(path) as tf:
        ep = tf.episode(0)
        full = ep.positions[()]
        reader = ep.reader(cached_chunks=1)
        for t in [39, 0, 17, 16, 15, 38, 1]:
            np.testing.assert_array_equal(reader[t], full[t])
        np.testing.assert_allclose(reader.speed(5, DT), np.linalg.norm(full[5] - full[4], axis=1) / DT, rtol=1e-5)
        np.testing.assert_allclose(reader.speed(0, DT), np.linalg.norm(full[1] - full[0], axis=1) / DT, rtol=1e-5)


def test_speed_colours_span_viridis():
    c = speed_colors(np.array([0.0, 0.5, 1.0, 7.0]), vmax=1.0)
    assert (c[0] == SPEED_LUT[0]).all() and (c[2] == SPEED_LUT[-1]).all() and (c[3] == SPEED_LUT[-1]).all()
    assert (c[1] == SPEED_LUT[127]).all()


def drawn(side) -> np.ndarray:
    """The particle positions a side's cloud holds, as float32."""
    return side.points.points.astype(np.float32)


@pytest.fixture(scope="module")
def rollout(tmp_path_factory):
    return write_rollout(tmp_path_factory.mktemp("r") / "r.h5", episodes=2, frames=30, side=5)


def test_a_frame_sends_its_particles_and_poses(rollout):
    with running_viewer(rollout, port=0) as (app, _):
        app.show(12)
        with TrajectoryFile(rollout) as tf:
            ep = tf.episode(0)
            truth, pred, poses = ep.positions[12], ep.predicted[12], ep.poses[12]
        # float16 on the wire: 2^-11 relative, 0.2 mm at these 0.3 m coordinates
        np.testing.assert_allclose(drawn(app.sides["truth"]), truth, atol=3e-4)
        np.testing.assert_allclose(drawn(app.sides["prediction"]), pred, atol=3e-4)
        np.testing.assert_allclose(app.sides["truth"].meshes[2].position, poses[2, :3])


def test_playback_advances_and_stops_at_the_end(rollout):
    with running_viewer(rollout, port=0) as (app, _):
        app.loop.value = False
        app.speed.value = 4.0
        app.set_playing(True)
        assert wait_until(lambda: not app.playing)
        assert app.frame == app.frames - 1 and app.slider.value == app.frames - 1


def test_episode_choice_loads_the_other_episode(rollout):
    with running_viewer(rollout, port=0) as (app, _):
        app.episode_menu.value = "00001"
        with TrajectoryFile(rollout) as tf:
            first = tf.episode(1).positions[0]
        assert app.ep.name == "00001" and app.frame == 0
        np.testing.assert_allclose(drawn(app.sides["truth"]), first, atol=3e-4)


def test_chamfer_curve_is_the_evaluation_metric(rollout):
    with running_viewer(rollout, port=0) as (app, _):
        assert wait_until(lambda: app.curve.done)
        with TrajectoryFile(rollout) as tf:
            ep = tf.episode(0)
            expected = 1000.0 * chamfer_curve(ep.predicted[()], ep.positions[()])
        np.testing.assert_allclose(app.curve.values, expected, rtol=1e-9)
        assert expected[-1] > 10.0  # the fixture's prediction drifts 30 mm: the curve is not trivially zero


def test_separate_rollout_must_share_episodes(tmp_path):
    truth = write_episodes(tmp_path / "e.h5", episodes=1, frames=10, side=3)
    other = write_rollout(tmp_path / "r.h5", episodes=2, frames=10, side=3)
    import h5py

    with h5py.File(other, "a") as f:  # rename its episodes so none matches
        for name in list(f["episodes"]):
            f["episodes"].move(name, f"9{name[1:]}")
    with pytest.raises(DataError, match="holds none of the episodes"):
        with running_viewer(truth, rollout=other, port=0):
            pass


def test_a_separate_rollout_adds_its_predictions(tmp_path):
    truth = write_episodes(tmp_path / "e.h5", episodes=2, frames=10, side=3)
    other = write_rollout(tmp_path / "r.h5", episodes=2, frames=10, side=3, drift=0.05)
    with running_viewer(truth, rollout=other, port=0) as (app, _):
        app.show(9)
        with TrajectoryFile(other) as tf:
            pred = tf.episode(0).predicted[9]
        assert set(app.sides) == {"truth", "prediction"}
        np.testing.assert_allclose(drawn(app.sides["prediction"]), pred, atol=3e-4)
