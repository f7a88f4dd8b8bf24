"""Gradients of the MPC cost with respect to the controls match finite differences."""

import numpy as np
import pytest
import torch
import trimesh

from fluidmanip.control.mpc import MPCSettings, PourTask, rollout_cost, tilt_poses
from fluidmanip.geometry import pose as pose_math
from fluidmanip.models.registry import build_model
from fluidmanip.simulator import GraphSettings, LearnedSimulator


def setup():
    torch.manual_seed(0)
    model = build_model("full", latent=8, steps=2).double()
    with torch.no_grad():
        for name, buf in model.named_buffers():
            if name.endswith("std"):
                buf.fill_(0.01)
        model.target.std.fill_(1e-4)
    sim = LearnedSimulator(model, GraphSettings(0.009, 0.0144))
    outer = trimesh.creation.box([0.06, 0.06, 0.08])
    sim.set_meshes([(outer.vertices, outer.faces)], [True])
    rng = np.random.default_rng(1)
    x = torch.tensor(rng.uniform(-0.02, 0.02, (60, 3)) + [0.0, 0.0, 0.048])  # particles above the box's top face
    hist = x.expand(6, 60, 3).clone()
    pose0 = torch.tensor(pose_math.IDENTITY)
    pose_hist = pose0.expand(5, 1, 7).clone()
    task = PourTask(jug=0, cup=0, axis=(1.0, 0.0, 0.0), pivot=(0.0, 0.03, 0.04), target=(0.0, 0.03, 0.04), fill=0.3)
    return sim, hist, pose_hist, pose0, task


def test_tilt_poses_rotate_about_the_pivot():
    task = PourTask(jug=0, cup=0, axis=(1.0, 0.0, 0.0), pivot=(0.0, 0.03, 0.04), target=(0, 0, 0), fill=0.1)
    pose0 = torch.tensor(pose_math.make_pose([0.1, 0.2, 0.3]))
    poses = tilt_poses(pose0, task, torch.tensor([0.0, 0.5, 1.0], dtype=torch.float64))
    pivot_world = pose_math.apply(poses.numpy(), np.array(task.pivot))
    np.testing.assert_allclose(pivot_world, np.broadcast_to(pivot_world[0], (3, 3)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(pose_math.quat_to_rotvec(poses[2, 3:].numpy())), 1.0, atol=1e-12)


@pytest.mark.slow
def test_cost_gradients_match_finite_differences():
    sim, hist, pose_hist, pose0, task = setup()
    others = pose0.expand(3, 1, 7).clone()
    zero = torch.zeros((), dtype=torch.float64)
    for stage in (1, 2):
        for ckpt in (True, False):
            settings = MPCSettings(checkpointing=ckpt)
            alpha = torch.tensor([0.01, -0.004, 0.006], dtype=torch.float64, requires_grad=True)
            cost, _ = rollout_cost(sim, hist, pose_hist, others, pose0, task, alpha, zero, zero, stage, settings)
            (grad,) = torch.autograd.grad(cost, alpha)
            eps = 1e-6
            fd = []
            for i in range(3):
                d = torch.zeros(3, dtype=torch.float64)
                d[i] = eps
                with torch.no_grad():
                    cp, _ = rollout_cost(sim, hist, pose_hist, others, pose0, task, alpha + d, zero, zero, stage, settings)
                    cm, _ = rollout_cost(sim, hist, pose_hist, others, pose0, task, alpha - d, zero, zero, stage, settings)
                fd.append((cp - cm) / (2 * eps))
            np.testing.assert_allclose(grad.numpy(), np.array(fd), rtol=1e-4, atol=1e-9)
            assert np.abs(grad.numpy()).max() > 0


@pytest.mark.slow
def test_control_pour_command_runs_end_to_end(tiny_dataset, tmp_path):
    """A few frames of MPC with a tiny model, then the ground-truth replay (smoke test of the whole command)."""
    import json
    import subprocess
    import sys

    from fluidmanip.training.train_config import TrainConfig
    from fluidmanip.training.train import train

    ck = train(TrainConfig(train=(str(tiny_dataset),), out=str(tmp_path / "m"), latent=8, processor_steps=1, steps=2,
                           stats_samples=2, valid_every=0), progress=False).checkpoint
    r = subprocess.run([sys.executable, "-m", "fluidmanip.cli", "control", "pour", "--target", "0.3", "--checkpoint", str(ck),
                        "--out", str(tmp_path / "pour"), "--frames", "6", "--horizon", "4", "--replan", "3", "--iterations", "1",
                        "--no-video"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    report = json.loads((tmp_path / "pour" / "report.json").read_text())
    data = np.load(tmp_path / "pour" / "controls.npz")
    assert data["jug_poses"].shape == (7, 7) and (tmp_path / "pour" / "fill.png").exists()
    assert data["fill_model"].shape == data["fill_ground_truth"].shape == data["angles"].shape[:1] == (7,)
    # The report's fills are the last frames of the curves. Both start from the same frame 0, the liquid in the jug;
    # in 6 frames of tilting from upright (at most the rate limit per frame) no liquid reaches the cup in the ground truth.
    assert report["fill_model"] == float(data["fill_model"][-1]) and report["fill_ground_truth"] == float(data["fill_ground_truth"][-1])
    assert report["target"] == 0.3 and report["frames"] == 6 and not report["closed_loop"]
    np.testing.assert_array_equal(data["fill_ground_truth"], 0.0)
    assert data["fill_model"][0] == 0.0
    assert np.all(np.abs(np.diff(data["angles"])) <= report["settings"]["max_rate"] + 1e-9)
    q = data["jug_poses"][:, 3:]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    # The replayed scene moves the jug along the planned poses (after the H copies of its first pose).
    scene = json.loads((tmp_path / "pour" / "scene.json").read_text())
    (jug,) = [o for o in scene["objects"] if (o.get("motion") or {}).get("type") == "trajectory"]
    np.testing.assert_allclose(np.asarray(jug["motion"]["poses"])[-7:], data["jug_poses"], atol=1e-9)
    # Closed loop with the calibration and return options, as in docs/protocols.md.
    r = subprocess.run([sys.executable, "-m", "fluidmanip.cli", "control", "pour", "--target", "0.3", "--checkpoint", str(ck),
                        "--out", str(tmp_path / "closed"), "--frames", "4", "--horizon", "3", "--replan", "2", "--iterations", "1",
                        "--closed-loop", "--return-rate", "0.03", "--gain-window", "0", "--gain-max", "2", "--no-split-switch",
                        "--project-crossings", "--no-video"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    report = json.loads((tmp_path / "closed" / "report.json").read_text())
    assert report["closed_loop"] and report["settings"]["return_rate"] == 0.03 and report["settings"]["gain_range"] == [0.2, 2.0]
    assert report["projected"] and not json.loads((tmp_path / "pour" / "report.json").read_text())["projected"]
    assert not report["settings"]["split_switch"] and len(report["plans"]) == 2


def test_rate_limit_is_smooth_and_keeps_a_gradient():
    from fluidmanip.control.mpc import integrate_angles

    alpha = torch.full((30,), 0.01, dtype=torch.float64, requires_grad=True)
    theta, raw = integrate_angles(alpha, torch.tensor(0.0, dtype=torch.float64), torch.tensor(0.0, dtype=torch.float64),
                                  max_angle=10.0, max_rate=0.03)
    rates = torch.diff(theta.detach(), prepend=torch.zeros(1, dtype=torch.float64))
    assert float(rates.max()) <= 0.03 + 1e-12  # never faster than the limit
    assert float(raw[-1]) > 0.29  # the raw rate integrates the accelerations unchanged
    theta[-1].backward()
    assert float(alpha.grad.abs().min()) > 0.0  # saturated, yet stage 2 can still turn it back
    # Without a limit it is the plain double integral.
    th, _ = integrate_angles(alpha.detach()[:3], torch.tensor(0.0, dtype=torch.float64), torch.tensor(0.0, dtype=torch.float64), 10.0)
    assert np.allclose(th.numpy(), [0.01, 0.03, 0.06])


def test_closed_loop_replans_from_the_plant_state():
    from fluidmanip.control.mpc import open_loop, run_mpc

    sim, hist, pose_hist, pose0, task = setup()
    frames = 4
    poses = pose0.expand(frames + 5, 1, 7).clone().numpy()
    calls = []

    def plant(control):
        calls.append(control.copy())
        return hist[-1].numpy() + 0.001 * len(calls)  # a "measured" state the model never predicted

    settings = MPCSettings(horizon=3, replan=2, iterations=1, predict_outflow=False)
    res = run_mpc(sim, hist, poses, task, frames, lambda x: 0.0, settings, plant=plant)
    assert len(calls) == frames and res.positions.shape == (frames + 1, 60, 3)
    for k in range(1, frames + 1):  # the applied trajectory is the plant's
        assert np.allclose(res.positions[k], hist[-1].numpy() + 0.001 * k)
    assert np.allclose(calls[-1][0], res.jug_poses[-1])  # the plant saw the jug poses the result reports
    model = open_loop(sim, hist, poses, 0, res.jug_poses)
    assert model.shape == res.positions.shape and not np.allclose(model[-1], res.positions[-1])


def test_calibration_gain_uses_recent_segments_and_its_range():
    from fluidmanip.control.mpc import calibration_gain

    pred, meas = [0.0, 0.1, 0.1, 0.1], [0.0, 0.1, 0.3, 0.3]
    assert np.isclose(calibration_gain(pred, meas, 0, 0.2, 5.0), 0.7 / 0.3)
    assert np.isclose(calibration_gain(pred, meas, 2, 0.2, 5.0), 3.0)  # the last two segments only
    assert calibration_gain(pred, meas, 2, 0.2, 2.0) == 2.0
    assert calibration_gain([0.0], [0.0], 3, 0.2, 5.0) == 1.0  # nothing to calibrate on yet


def test_switch_is_scheduled_inside_a_segment():
    """The plant moves 5 of the 60 particles into the cup per frame (fill +1/12 per frame); the model
    forecasts no arrivals. Target 0.45 with 4-frame segments: after one segment (fill 1/3) the measured
    flow closes the gap in 2 frames, so the switch comes at frame 6 rather than at the next replanning (8)."""
    from fluidmanip.control.mpc import run_mpc

    sim, hist, pose_hist, pose0, task = setup()
    frames, n = 12, hist.shape[1]
    poses = pose0.expand(frames + 5, 1, 7).clone().numpy()
    task = task.__class__(**{**task.__dict__, "fill": 0.45})

    def in_cup(x):
        return x[:, 2] > 5.0

    def run(split):
        calls = []

        def plant(control):
            calls.append(1)
            x = hist[-1].numpy().copy()
            x[: 5 * len(calls), 2] += 10.0
            return x

        settings = MPCSettings(horizon=4, replan=4, iterations=1, outflow_horizon=2, split_switch=split)
        return run_mpc(sim, hist, poses, task, frames, lambda x: float(in_cup(x).mean()), settings, plant=plant,
                       in_cup_fn=in_cup, particle_fill=1.0 / n)

    split, plain = run(True), run(False)
    assert split.stage_switch == 6 and np.isclose(split.fill_model[6], 0.5)
    assert plain.stage_switch == 8
    assert split.positions.shape == (frames + 1, 60, 3)


def test_forecasts_count_only_arrivals_in_the_cup():
    """A model that lets liquid already in the cup out over the rim must not read that as negative outflow.
    Here the "cup" holds the first half of the particles exactly where they are: the model moves every
    particle a little, so its forecasts lose all of them, but none arrives."""
    from fluidmanip.control.mpc import run_mpc

    sim, hist, pose_hist, pose0, task = setup()
    frames, n = 4, hist.shape[1]
    poses = pose0.expand(frames + 5, 1, 7).clone().numpy()
    start = hist[-1].numpy()

    def in_cup(x):
        return (np.abs(x - start).max(1) < 1e-12) & (np.arange(n) < n // 2)

    fill = lambda x: float(in_cup(x).mean())  # noqa: E731
    settings = MPCSettings(horizon=2, replan=2, iterations=1, outflow_horizon=1, split_switch=False)
    task = task.__class__(**{**task.__dict__, "fill": 0.9})

    def forecasts(**kw):
        res = run_mpc(sim, hist, poses, task, frames, fill, settings, plant=lambda c: start.copy(), **kw)
        return [p["forecast_final"] for p in res.log if "forecast_final" in p]

    assert np.allclose(forecasts(in_cup_fn=in_cup, particle_fill=1.0 / n), 0.5)  # the measured fill, nothing more
    assert np.allclose(forecasts(), 0.0)  # counted by fill alone, the forecast loses the cup's content


def test_return_profile_brings_the_jug_upright_and_holds():
    from fluidmanip.control.mpc import integrate_angles, return_profile

    settings = MPCSettings(max_rate=0.02, return_rate=0.03, outflow_horizon=5)
    theta0, omega0 = torch.tensor(1.2, dtype=torch.float64), torch.tensor(0.03, dtype=torch.float64)
    back = return_profile(theta0, omega0, settings)
    theta, _ = integrate_angles(back, theta0, omega0, 2.6, 0.03)
    n_back = back.shape[0] - 5
    rates = torch.diff(torch.cat([theta0[None], theta]))
    assert torch.allclose(rates[:n_back], torch.full((n_back,), -0.024, dtype=torch.float64))  # 80 % of the return limit
    assert abs(float(theta[n_back - 1])) < 0.024 and torch.allclose(rates[n_back:], torch.zeros(5, dtype=torch.float64))
