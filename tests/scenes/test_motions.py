import numpy as np
import pytest

from fluidmanip.errors import ConfigError
from fluidmanip.geometry import pose
from fluidmanip.scenes.motions import integrate_velocities, make_motion

DT = 1 / 60


def test_integrated_velocities_are_recovered():
    frames = 50
    t = np.arange(frames) * DT
    v = np.stack([np.sin(t), np.cos(2 * t), 0.1 * t], -1)
    w = np.stack([0.5 * np.ones_like(t), np.sin(3 * t), 0 * t], -1)
    poses = integrate_velocities(pose.make_pose([0, 0, 0.1]), v, w, DT)
    vv, ww = pose.velocities(poses[:-1], poses[1:], DT)
    np.testing.assert_allclose(ww, w[1:], atol=1e-9)
    np.testing.assert_allclose(vv, v[1:], atol=1e-9)


def test_pivot_stays_fixed_while_tilting():
    pivot = np.array([0.045, 0.0, 0.12])
    poses = make_motion({"type": "tilt", "axis": [0, 1, 0], "angle": 2.0, "speed": 1.5, "pivot": pivot.tolist()},
                        pose.make_pose([0.1, 0.2, 0.3]), 200, DT)
    world_pivot = pose.apply(poses, pivot)
    np.testing.assert_allclose(world_pivot, np.broadcast_to(world_pivot[0], world_pivot.shape), atol=1e-9)
    angle = np.linalg.norm(pose.quat_to_rotvec(poses[-1, 3:]))
    assert abs(angle - 2.0) < 1e-6


@pytest.mark.parametrize("spec, lin_max, ang_max", [
    # A 0.36 m/s change of velocity smoothed over 12 frames (0.2 s): at most 1.5 m/s^2 per axis (18 unsmoothed).
    ({"type": "velocities", "linear": [[0, [0.3, 0, 0]], [40, [0, 0, -0.2]]], "smoothing": 12}, 2.0, 1e-9),
    # 3 rad/s on a 3 cm circle: centripetal r w^2 = 0.27 m/s^2.
    ({"type": "circle", "radius": 0.03, "speed": 3.0}, 0.45, 1e-9),
    # 4 rad/s about the body's own axis, ramped up: no linear acceleration, 7.5 rad/s^2.
    ({"type": "spin", "speed": 4.0}, 1e-9, 10.0),
    # Minimum jerk peaks at 5.77 d / T^2: 0.1 m and 0.5 rad in 0.5 s give 2.3 m/s^2 and 11.5 rad/s^2.
    ({"type": "keyframes", "keys": [[30, [0, 0, 0.2], [0, 0.5, 0]], [80, [0.1, 0, 0.3], [0, 0, 0]]]}, 3.0, 15.0),
])
def test_motions_are_smooth(spec, lin_max, ang_max):
    """No jumps in velocity: accelerations stay within about 1.3 times what the smooth motion itself needs."""
    poses = make_motion(spec, pose.make_pose([0.03, 0, 0.1]), 120, DT)
    v, w = pose.velocities(poses[:-1], poses[1:], DT)
    assert np.abs(np.diff(v, axis=0) / DT).max() < lin_max
    assert np.abs(np.diff(w, axis=0) / DT).max() < ang_max


def test_noise_bursts_are_reproducible_and_abrupt():
    spec = {"type": "velocities", "linear": [[0, [0.1, 0, 0]]], "noise": {"seed": 4, "bursts": 3}}
    a = make_motion(spec, pose.IDENTITY, 200, DT)
    b = make_motion(spec, pose.IDENTITY, 200, DT)
    clean = make_motion({"type": "velocities", "linear": [[0, [0.1, 0, 0]]]}, pose.IDENTITY, 200, DT)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - clean).max() > 1e-3


def test_bad_motion_specs_give_clear_errors():
    with pytest.raises(ConfigError, match="unknown; choose one of"):
        make_motion({"type": "wobble"}, pose.IDENTITY, 10, DT)
    with pytest.raises(ConfigError, match="unknown parameter"):
        make_motion({"type": "spin", "sped": 3}, pose.IDENTITY, 10, DT)


def test_keyframes_past_the_end_are_cut_not_rejected():
    """A 200-frame episode of a scripted motion whose keys reach frame 262 is the first 200 frames of the full one."""
    spec = {"type": "keyframes", "keys": [[40, [0, 0, 0.2], [0, 0.5, 0]], [262, [0.1, 0, 0.3], [0, 0, 0]]]}
    long = make_motion(spec, pose.make_pose([0.03, 0, 0.1]), 415, DT)
    short = make_motion(spec, pose.make_pose([0.03, 0, 0.1]), 200, DT)
    np.testing.assert_array_equal(short, long[:200])
    assert np.abs(short[-1] - short[-2]).max() > 1e-5  # still moving at the cut: the motion was not squeezed in
    with pytest.raises(ConfigError, match="must be positive and increase"):
        make_motion({"type": "keyframes", "keys": [[50, [0, 0, 0], [0, 0, 0]], [50, [0, 0, 1], [0, 0, 0]]]}, pose.IDENTITY, 100, DT)
