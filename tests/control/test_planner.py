"""The MPC planner's parts: stage costs by registry, and the stage machine driven one stage at a time."""

import numpy as np
import torch

from fluidmanip.control import mpc
from test_mpc import setup


def test_a_registered_stage_cost_is_the_one_rollout_cost_uses():
    sim, hist, pose_hist, pose0, task = setup()
    others = pose0.expand(3, 1, 7).clone()
    zero = torch.zeros((), dtype=torch.float64)
    alpha = torch.tensor([0.01, -0.02, 0.005], dtype=torch.float64)
    settings = mpc.MPCSettings(horizon=3, smooth=2.0, checkpointing=False)
    seen = []

    @mpc.stage_cost(7)
    def height(total, x, jug_pose, theta, target_world, settings):
        seen.append(float(theta))
        return total + x[:, 2].mean()

    try:
        cost, x_end = mpc.rollout_cost(sim, hist, pose_hist, others, pose0, task, alpha, zero, zero, 7, settings)
        theta, _ = mpc.integrate_angles(alpha, zero, zero, settings.max_angle, settings.max_rate)
        assert np.allclose(seen, theta.numpy())  # called once per frame, with that frame's tilt
        # the smoothness term plus the registered term, frame by frame
        _, x1 = mpc.rollout_cost(sim, hist, pose_hist, others[:1], pose0, task, alpha[:1], zero, zero, 7, settings)
        assert cost.item() > 2.0 * float((alpha**2).sum()) + 2 * x1[:, 2].mean().item()
    finally:
        del mpc.STAGE_COSTS[7]
    assert set(mpc.STAGE_COSTS) == {int(mpc.Stage.FILL), int(mpc.Stage.RETURN)}


def test_stages_one_at_a_time():
    sim, hist, pose_hist, pose0, task = setup()
    frames = 4
    poses = pose0.expand(frames + 5, 1, 7).clone().numpy()
    planner = mpc.PourPlanner(sim, hist, poses, task, lambda x: 0.0, mpc.MPCSettings(horizon=3, replan=2, iterations=1,
                                                                                  outflow_horizon=1))
    assert planner.stage == mpc.Stage.FILL
    others = planner.poses[planner.h:planner.h + 3]
    diag = planner.forecast(0)  # the model forecasts no arrivals: no switch, but a forecast was made
    assert planner.stage == mpc.Stage.FILL and diag["forecast_final"] == 0.0
    planner.optimise(others)
    planner.apply(others, 2)
    assert len(planner.out_pos) == 3 and planner.alpha.shape == (3,) and float(planner.alpha[-1]) == 0.0
    planner.switch_in = 0
    planner.scheduled_switch(2)
    assert planner.stage == mpc.Stage.RETURN and planner.switch == 2 and planner.switch_in is None
    assert planner.forecast(2) == {}  # stage 2 makes no forecasts
