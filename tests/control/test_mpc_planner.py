"""The MPC planner step by step, on a stub learned step whose every number can be worked out by hand.

The learned step (``advance``) is replaced by constant-velocity motion, ``x_next = 2 x - x_prev``, and the
"cup" is the half-space ``z < 0``. The test liquid falls 1 cm per frame: particle ``i`` starts at
``z = 0.01 (a_i - 0.5)`` and is in the cup from frame ``a_i`` on, so the fill curve, the model's forecasts and
the arrivals are known in advance. With ``lr=0`` and ``init_scale=0`` the jug stays upright in stage 1 (the
plan stays zero), which makes the "return upright now" manoeuvre one frame long.
"""

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from fluidmanip.control import mpc
from fluidmanip.control.mpc import (STAGE_COSTS, MPCSettings, PourPlanner, PourTask, _window, calibration_gain,
                                    integrate_angles, open_loop, return_profile, rollout_cost, run_mpc, stage_cost,
                                    tilt_poses)
from fluidmanip.geometry import pose as pose_math

H = 2  # frames of history
F64 = torch.float64
RAW = 0.02 * math.atanh(0.8)  # raw rate whose tanh-limited value is 80 % of a 0.02 rad / frame limit


class ConstantVelocity:
    """Stands in for the learned step; records what it was given."""

    def __init__(self):
        self.calls = []

    def __call__(self, model, settings, meshes, hist, pose_hist, control):
        self.calls.append(SimpleNamespace(args=(model, settings, meshes), control=control.detach().clone(),
                                          dtypes={hist.dtype, pose_hist.dtype, control.dtype}))
        assert hist.shape[0] == H + 1 and pose_hist.shape[0] == H and control.shape == pose_hist.shape[1:]
        x = 2 * hist[-1] - hist[-2]
        return torch.cat([hist[1:], x[None]], 0), torch.cat([pose_hist[1:], control[None]], 0)


@pytest.fixture
def model(monkeypatch):
    step = ConstantVelocity()
    monkeypatch.setattr(mpc, "advance", step)
    return step


def stub_sim(dtype=F64):
    return SimpleNamespace(model="model", settings="graph settings", meshes="meshes", device=torch.device("cpu"), dtype=dtype)


def falling(arrivals) -> torch.Tensor:
    """History ``[H + 1, N, 3]`` of particles falling 1 cm / frame; particle ``i`` is in the cup from frame ``arrivals[i]``."""
    a = np.asarray(arrivals, dtype=float)
    x0 = np.zeros((len(a), 3))
    x0[:, 0] = 0.001 * np.arange(len(a))
    x0[:, 2] = 0.01 * (a - 0.5)
    return torch.tensor(np.stack([x0 + [0.0, 0.0, 0.01 * (H - j)] for j in range(H + 1)]))


def in_cup(x):
    return x[:, 2] < 0.0


def fill(x):
    return float(in_cup(x).mean())


class Plant:
    """The ground truth: the same falling liquid, one frame per call."""

    def __init__(self, hist0):
        self.x0, self.controls = hist0[-1].numpy().copy(), []

    def __call__(self, control):
        self.controls.append(control.copy())
        return self.x0 + [0.0, 0.0, -0.01 * len(self.controls)]


def moving_poses(frames, q=2):
    """Poses ``[frames + H, q, 7]``; object ``j`` sits at x = j / 10 and moves 1 mm along y per frame index."""
    p = np.broadcast_to(pose_math.IDENTITY, (frames + H, q, 7)).copy()
    p[:, :, 0] = 0.1 * np.arange(q)
    p[:, :, 1] = 0.001 * np.arange(frames + H)[:, None]
    return p


TASK = PourTask(jug=0, cup=1, axis=(1.0, 0.0, 0.0), pivot=(0.0, 0.03, 0.04), target=(0.0, 0.03, 0.04), fill=0.5)
STILL = dict(horizon=3, replan=2, iterations=1, lr=0.0, init_scale=0.0, outflow_horizon=1)  # the jug stays upright
ARRIVALS = [1, 2, 3, 4, 4, 4, 7, 8]  # fill 0.25 at frame 2, 0.75 at frames 4-6, 1.0 at frame 8


def tilt_reference(pose0, axis, pivot, theta, body_points):
    """World positions of body points of a jug tilted by ``theta`` about ``axis`` through ``pivot`` (Rodrigues)."""
    n = np.asarray(axis, float) / np.linalg.norm(axis)
    c = pose_math.apply(pose0, np.asarray(pivot, float))
    k = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    r = np.eye(3) + math.sin(theta) * k + (1 - math.cos(theta)) * k @ k
    return c + (pose_math.apply(pose0, body_points) - c) @ r.T


# --- the pieces -------------------------------------------------------------------------------------------------


def test_window_holds_the_last_pose_past_the_end():
    poses = torch.arange(4 * 6 * 7, dtype=F64).reshape(4, 6, 7)  # 6 objects: more objects than frames asked for
    w = _window(poses, 2, 5)
    assert w.shape == (5, 6, 7)
    torch.testing.assert_close(w[:2], poses[2:4])
    torch.testing.assert_close(w[2:], poses[3].expand(3, 6, 7))
    torch.testing.assert_close(_window(poses, 0, 3), poses[:3])
    two = poses[:, :2]
    torch.testing.assert_close(_window(two, 3, 3), two[3].expand(3, 2, 7))


def test_calibration_gain_pools_the_last_segments_with_flow():
    # Segments (forecast, measured): the third had a forecast flow that did not come, the fourth an unforecast
    # one, the fifth none at all (left out of the window).
    pred, meas = [0.2, 0.1, 0.05, 0.0, 0.0], [0.2, 0.3, 0.0, 0.1, 0.0]
    assert math.isclose(calibration_gain(pred, meas, 3, 0.2, 5.0), 0.4 / 0.15)
    assert math.isclose(calibration_gain(pred, meas, 0, 0.2, 5.0), 0.6 / 0.35)
    assert calibration_gain(pred, meas, 1, 0.2, 5.0) == 1.0  # the last one with flow had no forecast flow
    assert math.isclose(calibration_gain(pred, meas, 2, 0.2, 5.0), 0.1 / 0.05)
    assert calibration_gain([0.5], [0.01], 0, 0.2, 5.0) == 0.2  # clipped from below
    assert calibration_gain([0.005], [0.05], 0, 0.2, 5.0) == 1.0  # too little forecast flow to divide by


def test_integrate_angles_stays_in_the_tilt_range():
    zero = torch.zeros((), dtype=F64)
    th, _ = integrate_angles(torch.tensor([-0.1, 0.0, 0.0], dtype=F64), zero, zero, 2.6)
    torch.testing.assert_close(th, torch.tensor([-0.1, -0.2, -0.2], dtype=F64))
    th, _ = integrate_angles(torch.tensor([0.06, 0.0, 0.0], dtype=F64), torch.tensor(2.5, dtype=F64), zero, 2.6)
    torch.testing.assert_close(th, torch.tensor([2.56, 2.6, 2.6], dtype=F64))


def test_return_profile_without_rate_limit_and_for_a_nearly_upright_jug():
    # No limit at all: 0.16 rad / frame back; 0.5 rad take ceil(3.125) = 4 frames, the first cancelling the rate.
    settings = MPCSettings(max_rate=float("inf"), outflow_horizon=3)
    back = return_profile(torch.tensor(0.5, dtype=F64), torch.tensor(0.02, dtype=F64), settings)
    torch.testing.assert_close(back, torch.tensor([-0.18, 0, 0, 0, 0.16, 0, 0], dtype=F64))
    # 0.01 rad is less than one frame at 0.016 rad / frame; no frames to hold still gives one.
    settings = MPCSettings(max_rate=0.02, outflow_horizon=0)
    back = return_profile(torch.tensor(0.01, dtype=F64), torch.tensor(0.0, dtype=F64), settings)
    torch.testing.assert_close(back, torch.tensor([-RAW, RAW], dtype=F64))


def test_tilt_poses_rotate_about_any_axis_through_the_pivot():
    q0 = pose_math.quat_from_axis_angle([0.3, -0.5, 0.8], 0.9)
    pose0 = pose_math.make_pose([0.1, -0.2, 0.3], q0)
    task = PourTask(jug=0, cup=1, axis=(1.0, 2.0, 2.0), pivot=(0.02, 0.03, 0.04), target=(0, 0, 0), fill=0.1)  # not unit
    thetas = [0.0, 0.3, -0.7]
    poses = tilt_poses(torch.tensor(pose0), task, torch.tensor(thetas, dtype=F64)).numpy()
    body = np.array([[0.02, 0.03, 0.04], [0.0, 0.0, 0.0], [0.05, -0.01, 0.02], [-0.03, 0.04, 0.01]])
    for pose, theta in zip(poses, thetas):
        np.testing.assert_allclose(pose_math.apply(pose, body), tilt_reference(pose0, task.axis, task.pivot, theta, body),
                                   rtol=0, atol=1e-14)


def test_rollout_cost_by_hand(model):
    """Both stage costs over three frames of the constant-velocity step, the jug in the middle of three objects."""
    task = PourTask(jug=1, cup=2, axis=(1.0, 0.0, 0.0), pivot=(0.0, 0.03, 0.04), target=(0.0, 0.03, 0.04), fill=0.5)
    hist = falling([1, 2, 3, 5])
    pose0 = torch.tensor(pose_math.make_pose([0.1, 0.0, 0.0]))
    others = torch.tensor(moving_poses(1, q=3)[:3])  # 3 frames
    pose_hist = others[:H].clone()
    alpha = torch.tensor([0.01, 0.0, -0.005], dtype=F64)
    settings = MPCSettings(max_rate=0.02, return_rate=0.03, smooth=100.0, tilt_weight=0.01, max_angle=2.6)
    omega = [0.01, 0.01, 0.005]

    # Stage 2 from near the limit: the squared tilt, at the return rate limit, clamped to max_angle.
    theta, th = [], 2.59
    for w in omega:
        th = th + 0.03 * math.tanh(w / 0.03)
        theta.append(min(th, 2.6))
    sim = stub_sim()
    cost, x = rollout_cost(sim, hist, pose_hist, others, pose0, task, alpha, torch.tensor(2.59, dtype=F64),
                           torch.tensor(0.0, dtype=F64), 2, settings)
    assert theta[-1] == 2.6 and theta[0] < 2.6
    assert math.isclose(float(cost), 100 * 0.000125 + sum(t * t for t in theta), rel_tol=1e-12)
    x0, v = hist[-1].numpy(), hist[-1].numpy() - hist[-2].numpy()
    np.testing.assert_allclose(x.numpy(), x0 + 3 * v, atol=1e-15)  # the final positions, three frames on

    # The controls: the other objects' poses of each frame, the tilted jug in its place.
    assert len(model.calls) == 3 and all(c.args == ("model", "graph settings", "meshes") for c in model.calls)
    for t, call in enumerate(model.calls):
        assert call.control.shape == (3, 7)
        torch.testing.assert_close(call.control[[0, 2]], others[t, [0, 2]])
    np.testing.assert_allclose(pose_math.apply(model.calls[2].control[1].numpy(), np.array(task.pivot)),
                               pose_math.apply(pose0.numpy(), np.array(task.pivot)), atol=1e-15)

    # Stage 1 from upright: the attractor is the pivot, which the tilt does not move; the stage-1 rate limit.
    theta, th = [], 0.0
    for w in omega:
        th = th + 0.02 * math.tanh(w / 0.02)
        theta.append(th)
    c = np.array([0.1, 0.03, 0.04])
    spread = sum(np.mean(np.sum((x0 + (t + 1) * v - c) ** 2, -1)) for t in range(3))
    cost, _ = rollout_cost(sim, hist, pose_hist, others, pose0, task, alpha, torch.tensor(0.0, dtype=F64),
                           torch.tensor(0.0, dtype=F64), 1, settings)
    assert math.isclose(float(cost), 100 * 0.000125 + spread + 0.01 * sum(2.6 - t for t in theta), rel_tol=1e-12)


def test_a_registered_stage_cost_is_the_one_rolled_out(model):
    """A new stage is one decorated function (here a cost that counts the frames)."""
    task = dataclasses.replace(TASK, jug=0)
    hist, pose0 = falling([1, 2]), torch.tensor(pose_math.IDENTITY)
    others = pose0.expand(4, 1, 7).clone()

    def frames_cost(total, x, jug_pose, theta, target_world, settings):
        return total + 1.0

    try:
        assert stage_cost(3)(frames_cost) is frames_cost
        cost, _ = rollout_cost(stub_sim(), hist, others[:H], others, pose0, task, torch.zeros(4, dtype=F64),
                               torch.tensor(0.0, dtype=F64), torch.tensor(0.0, dtype=F64), 3, MPCSettings())
        assert float(cost) == 4.0
    finally:
        STAGE_COSTS.pop(3, None)


# --- applying a plan --------------------------------------------------------------------------------------------


def planner(frames=12, q=3, jug=1, arrivals=ARRIVALS, **kw):
    task = dataclasses.replace(TASK, jug=jug, cup=0 if jug else 1)
    settings = MPCSettings(**{"max_rate": 0.02, "return_rate": 0.05, **STILL, **kw})
    p = PourPlanner(stub_sim(), falling(arrivals), moving_poses(frames, q), task, fill, settings)
    return p, _window(p.poses, p.h, settings.horizon)


def expected_angles(theta0, omega0, alpha, limit=0.02, lo=-0.2, hi=2.6):
    """The tilt of each frame: the rate ``limit * tanh(raw / limit)`` integrated, then clamped to the range."""
    out, th, om = [], theta0, omega0
    for a in alpha:
        om += a
        th += limit * math.tanh(om / limit)
        out.append(min(max(th, lo), hi))
    return out


def test_apply_follows_the_plan_across_segments(model):
    """Two segments applied one after the other are the plan integrated in one go (stage 1's rate limit, not the
    return rate), and the model steps under the tilted jug with the other objects' poses."""
    alpha = [0.002, -0.001, 0.003, 0.0, -0.002, 0.0]
    p, others = planner(horizon=6)
    p.alpha = torch.tensor(alpha, dtype=F64)
    p.theta, p.omega = torch.tensor(0.05, dtype=F64), torch.tensor(0.005, dtype=F64)
    p.apply(others, 3)
    p.apply(_window(p.poses, p.h + 3, 6), 3)
    want = expected_angles(0.05, 0.005, alpha)
    np.testing.assert_allclose(p.out_theta, [0.0] + want, rtol=0, atol=1e-15)
    assert max(want) < 0.2
    # The model's rollout of the applied frames, and what it was given.
    x0, v = p.out_pos[0], p.out_pos[0] - falling(ARRIVALS)[-2].numpy()
    np.testing.assert_allclose(np.stack(p.out_pos), [x0 + t * v for t in range(7)], atol=1e-15)
    assert p.out_fill == [fill(x) for x in p.out_pos]
    assert len(model.calls) == 6 and all(c.args == ("model", "graph settings", "meshes") for c in model.calls)
    poses = moving_poses(12, 3)
    body = np.array([[0.0, 0.03, 0.04], [0.01, 0.0, 0.0], [0.0, -0.02, 0.05]])
    for t, call in enumerate(model.calls):
        np.testing.assert_allclose(call.control[[0, 2]].numpy(), poses[H + t, [0, 2]])
        np.testing.assert_allclose(pose_math.apply(call.control[1].numpy(), body),
                                   tilt_reference(poses[H - 1, 1], p.task.axis, p.task.pivot, want[t], body), atol=1e-15)


@pytest.mark.parametrize("side", ["top", "bottom"])
def test_a_jug_at_its_tilt_limit_stops(model, side):
    """Run into the limit, the jug stops there: the next plan moves it away from the limit at once."""
    theta0, omega0, push = (2.55, 0.02, -0.004) if side == "top" else (-0.15, -0.02, 0.004)
    p, others = planner(horizon=4)
    p.alpha = torch.zeros(4, dtype=F64)
    p.theta, p.omega = torch.tensor(theta0, dtype=F64), torch.tensor(omega0, dtype=F64)
    p.apply(others, 4)
    limit = 2.6 if side == "top" else -0.2
    assert p.out_theta[-1] == limit and p.out_theta[-2] != limit
    p.alpha = torch.full((4,), push, dtype=F64)
    p.apply(others, 4)
    np.testing.assert_allclose(p.out_theta[-4:], expected_angles(limit, 0.0, [push] * 4), rtol=0, atol=1e-15)


@pytest.mark.parametrize("omega0", [0.06, -0.06])
def test_a_wound_up_rate_is_cut_to_one_and_a_half_times_the_limit(model, omega0):
    """Past saturation the raw rate is held at 1.5 x the stage's limit (0.02, not the return rate 0.05)."""
    p, others = planner(horizon=4)
    p.alpha = torch.zeros(4, dtype=F64)
    p.theta, p.omega = torch.tensor(1.0, dtype=F64), torch.tensor(omega0, dtype=F64)
    p.apply(others, 2)
    p.apply(others, 2)
    first = expected_angles(1.0, omega0, [0.0, 0.0])
    np.testing.assert_allclose(p.out_theta[1:], first + expected_angles(first[-1], math.copysign(0.03, omega0), [0.0, 0.0]),
                               rtol=0, atol=1e-15)


def test_one_adam_step_moves_every_acceleration_by_the_learning_rate(model):
    """From a zero plan the tilt-progress term pulls every acceleration up; Adam's first step is lr per entry."""
    p, others = planner(horizon=3, lr=0.01, iterations=1)
    p.optimise(others)
    np.testing.assert_allclose(p.alpha.detach().numpy(), [0.01, 0.01, 0.01], rtol=1e-5)


def test_initial_plan_comes_from_the_seed(model):
    draws = []

    def initial(seed):
        draws.append(seed)
        torch.manual_seed(len(draws))  # the global generator's state must not matter
        return planner(horizon=200, init_scale=1e-3, seed=seed)[0].alpha.numpy()

    a, b = initial(0), initial(0)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, initial(1))
    assert 0.7e-3 < a.std() < 1.3e-3 and abs(a.mean()) < 3e-4


# --- whole pours ------------------------------------------------------------------------------------------------


def test_open_loop_pour_switches_when_the_forecast_reaches_the_target(model):
    """Without a plant the plan is applied to the model; the forecast is the model's fill two frames on
    (return 1 frame, hold 1). At frame 2 it reaches 0.75 exactly: stage 2 starts there, from the return
    manoeuvre the forecast assumed (one frame back at 80 % of the limit, then still)."""
    frames = 8
    poses = moving_poses(frames)
    hist0 = falling(ARRIVALS)
    settings = MPCSettings(**STILL, split_switch=False)
    res = run_mpc(stub_sim(), hist0, poses, dataclasses.replace(TASK, fill=0.75), frames, fill, settings)
    assert res.stage_switch == 2
    assert [p["stage"] for p in res.log] == [1, 2, 2, 2] and [p["frame"] for p in res.log] == [0, 2, 4, 6]
    assert [p["gain"] for p in res.log[:2]] == [1.0, 1.0] and "gain" not in res.log[2]
    assert [p["forecast_final"] for p in res.log[:2]] == [0.25, 0.75]
    assert [p["growth"] for p in res.log[:2]] == [0.0, 0.25]
    # The costs: at frame 0 the zero plan's spread about the rim point plus the tilt shortfall; at frame 2 the
    # return's accelerations and squared tilts.
    x0, v = hist0[-1].numpy(), hist0[-1].numpy() - hist0[-2].numpy()
    rim = pose_math.apply(poses[H - 1, 0], np.array(TASK.target))
    spread = sum(np.mean(np.sum((x0 + t * v - rim) ** 2, -1)) for t in (1, 2, 3))
    assert math.isclose(res.log[0]["cost"], spread + 3 * 0.01 * 2.6, rel_tol=1e-12)
    assert math.isclose(res.log[1]["cost"], 100 * 2 * RAW**2 + 3 * 0.016**2, rel_tol=1e-9)
    # The applied tilt: upright, then back by 0.016 rad and held.
    np.testing.assert_allclose(res.angles, [0.0] * 3 + [-0.016] * 6, rtol=0, atol=1e-15)
    np.testing.assert_allclose(res.jug_poses[0], poses[H - 1, 0], rtol=0, atol=1e-15)  # the jug's pose at the start
    body = np.array([[0.0, 0.03, 0.04], [0.01, 0.0, 0.0], [0.0, -0.02, 0.05]])
    for pose, theta in zip(res.jug_poses, res.angles):
        np.testing.assert_allclose(pose_math.apply(pose, body), tilt_reference(poses[H - 1, 0], TASK.axis, TASK.pivot, theta, body),
                                   atol=1e-15)
    # The rollout is the model's, from the last frame of the history.
    np.testing.assert_allclose(res.positions, [x0 + t * v for t in range(frames + 1)], atol=1e-15)
    np.testing.assert_array_equal(res.fill_model, [0, 1 / 8, 2 / 8, 3 / 8, 6 / 8, 6 / 8, 6 / 8, 7 / 8, 1])
    for t, call in zip((6, 7), model.calls[-2:]):  # the last applied frames see the cup's poses of their frame
        np.testing.assert_allclose(call.control[1].numpy(), poses[H + t, 1])


def test_without_outflow_prediction_the_measured_fill_switches(model):
    """The paper's rule: stage 2 once the fill measured after a segment reaches the target (0.75 at frame 4)."""
    frames = 8
    settings = MPCSettings(**STILL, predict_outflow=False)
    res = run_mpc(stub_sim(), falling(ARRIVALS), moving_poses(frames), dataclasses.replace(TASK, fill=0.75), frames, fill,
                  settings)
    assert res.stage_switch == 4
    assert [p["stage"] for p in res.log] == [1, 1, 2, 2]
    assert all("forecast_final" not in p for p in res.log)


def closed_loop(target, frames=8, particle_fill=1 / 16, **kw):
    hist0 = falling(ARRIVALS)
    plant = Plant(hist0)
    settings = MPCSettings(**{**STILL, "split_switch": False, **kw})
    return run_mpc(stub_sim(), hist0, moving_poses(frames), dataclasses.replace(TASK, fill=target), frames, fill, settings,
                   plant=plant, in_cup_fn=in_cup, particle_fill=particle_fill)


def test_closed_loop_forecasts_are_calibrated_on_the_measured_segments(model):
    """The model counts each arrival as 1/16 of the cup, the plant's fill rises 1/8 per particle: once segments
    with flow are measured, the gain is 2. Per replanning (frame f0, fill F):

    * f0 = 0: no data, gain 1, arrivals at frames 1-2: 0 + 2/16 = 0.125; no growth yet;
    * f0 = 2: F = 0.25, four arrivals at 3-4: 0.25 + 2 * 4/16 = 0.75; the forecast grew (0.75 - 0.125) / 2;
    * f0 = 4: F = 0.75, none at 5-6: 0.75; the fill rose (0.75 - 0.25) / 2 over the last segment;
    * f0 = 6: one arrival each at 7 and 8: 0.75 + 2 * 2/16 = 1.0, the target; the forecast grew 0.25 / 2.
    """
    res = closed_loop(1.0)
    fc = [p for p in res.log if "forecast_final" in p]
    assert [p["frame"] for p in fc] == [0, 2, 4, 6]
    assert [p["gain"] for p in fc] == [1.0, 2.0, 2.0, 2.0]
    assert [p["forecast_final"] for p in fc] == [0.125, 0.75, 0.75, 1.0]
    assert [p["growth"] for p in fc] == [0.0, 0.3125, 0.25, 0.125]
    assert res.stage_switch == 6
    np.testing.assert_array_equal(res.fill_model, [0, 1 / 8, 2 / 8, 3 / 8, 6 / 8, 6 / 8, 6 / 8, 7 / 8, 1])


def test_closed_loop_waits_for_measured_flow_before_trusting_the_forecast(model):
    """The first forecast (0.125) already reaches a 0.1 target, but the plant has shown no flow to check the
    model on yet: the switch waits for the next replanning."""
    res = closed_loop(0.1)
    assert res.log[0]["forecast_final"] == 0.125 and res.log[0]["stage"] == 1
    assert res.stage_switch == 2


def test_split_switch_one_frame_into_the_segment(model):
    """At frame 2 the forecast is 0.75 and grows 0.3125 per frame: a 0.8 target is one frame away
    (ceil(0.05 / 0.3125) = 1), so stage 2 starts at frame 3, inside the segment."""
    res = closed_loop(0.8, split_switch=True)
    assert res.stage_switch == 3
    assert [p["frame"] for p in res.log][:3] == [0, 2, 3]


def test_slow_growth_does_not_split_the_segment(model):
    """Uncalibrated, each arrival counted as 1/32 of the cup: at frame 2 the forecast is 0.375 and grows
    (0.375 - 0.0625) / 2 per frame, so a 0.7 target is 2.08 frames away, past the 2-frame segment: no split,
    the switch waits for the next replanning (forecast 0.75)."""
    res = closed_loop(0.7, particle_fill=1 / 32, split_switch=True, calibrate=False)
    fc = [p for p in res.log if "forecast_final" in p]
    assert [p["forecast_final"] for p in fc] == [0.0625, 0.375, 0.75]
    assert [p["growth"] for p in fc] == [0.0, 0.15625, 0.25]
    assert res.stage_switch == 4
    assert all(p["frame"] % 2 == 0 for p in res.log)


def test_one_frame_segments_measure_the_flow_per_frame(model):
    """With replan = 1 the fill's rise over the last segment is its rise over one frame."""
    hist0 = falling([1, 1, 1, 1, 9, 9, 9, 9])  # half the cup arrives at frame 1, then nothing until frame 9
    settings = MPCSettings(**{**STILL, "replan": 1, "outflow_horizon": 1})
    res = run_mpc(stub_sim(), hist0, moving_poses(3), dataclasses.replace(TASK, fill=0.9), 3, fill, settings)
    # Frame 1: the fill rose 0.5 in one frame; the forecast (0.5) grew 0 since frame 0's (0.5).
    assert res.log[1]["frame"] == 1 and res.log[1]["forecast_final"] == 0.5 and res.log[1]["growth"] == 0.5


def test_the_planner_works_in_the_simulators_precision(model):
    """Float64 inputs (history, poses, the plant's positions) with a float32 model: everything the model gets,
    and everything returned, is float32."""
    frames = 4
    hist0 = falling(ARRIVALS)
    settings = MPCSettings(**STILL)
    res = run_mpc(stub_sim(torch.float32), hist0, moving_poses(frames), TASK, frames, fill, settings, plant=Plant(hist0),
                  in_cup_fn=in_cup, particle_fill=1 / 8)
    assert model.calls and all(c.dtypes == {torch.float32} for c in model.calls)
    assert res.jug_poses.dtype == res.positions.dtype == np.float32
    model.calls.clear()
    out = open_loop(stub_sim(torch.float32), hist0, moving_poses(frames), 0, res.jug_poses.astype(np.float64))
    assert out.dtype == np.float32 and model.calls and all(c.dtypes == {torch.float32} for c in model.calls)


def test_open_loop_replays_the_jug_poses_through_the_model(model):
    """The replay: frame t's control is the scene's poses of frame t with the jug's replaced; the rollout starts
    from the history's last frame."""
    hist0 = falling([1, 2, 3])
    poses = moving_poses(4)  # the replay's 4 steps read poses[H .. H + 3]
    jug_poses = np.broadcast_to(pose_math.IDENTITY, (5, 7)).copy()
    jug_poses[:, 2] = 0.01 * np.arange(5)
    out = open_loop(stub_sim(), hist0, poses, 0, jug_poses)
    x0, v = hist0[-1].numpy(), hist0[-1].numpy() - hist0[-2].numpy()
    np.testing.assert_allclose(out, [x0 + t * v for t in range(5)], atol=1e-15)
    assert len(model.calls) == 4
    for t, call in enumerate(model.calls, start=1):
        np.testing.assert_array_equal(call.control[0].numpy(), jug_poses[t])
        np.testing.assert_array_equal(call.control[1].numpy(), poses[H + t - 1, 1])


def test_progress_bar_counts_the_frames_only_when_asked(model, capsys):
    hist0 = falling(ARRIVALS)
    settings = MPCSettings(**STILL)
    run_mpc(stub_sim(), hist0, moving_poses(5), TASK, 5, fill, settings)
    PourPlanner(stub_sim(), hist0, moving_poses(5), TASK, fill, settings).run(5)
    assert capsys.readouterr().err == ""
    run_mpc(stub_sim(), hist0, moving_poses(5), TASK, 5, fill, settings, progress=True)
    err = capsys.readouterr().err
    assert "5/5" in err and "100%" in err


def test_window_past_the_end_holds_the_last_pose():
    poses = torch.arange(3 * 7, dtype=torch.float64).reshape(3, 1, 7)
    w = _window(poses, 5, 2)
    assert w.shape == (2, 1, 7) and torch.equal(w, poses[-1:].expand(2, -1, -1))


@pytest.mark.parametrize("name", ["horizon", "replan", "iterations"])
def test_settings_refuse_a_plan_with_nothing_to_do(name):
    with pytest.raises(ValueError, match=f"{name} must be at least 1"):
        MPCSettings(**{name: 0})
