"""Float64 finite-difference checks of the learned step and of a multi-step MPC rollout, where only the
model carries the gradient.

The controls reach the particles only through the network (the integrator does not see them, the crossing
projection is off), so the gradient with respect to them is the model's alone. In the MPC cost the smoothness
and tilt-progress terms are set to zero and the stage-1 attractor is the tilt pivot, which the tilt does not
move: the whole gradient of the cost then flows through the model's rollout. Tolerances are relative to the
largest finite difference, since the quantities are small (metres, accelerations of ~1e-3 m / frame^2).
"""

import numpy as np
import pytest
import torch

from fluidmanip.control.mpc import MPCSettings, rollout_cost
from fluidmanip.simulator import advance

from test_mpc import setup

EPS = 1e-6


def model_sim():
    sim, hist, pose_hist, pose0, task = setup()
    with torch.no_grad():
        sim.model.target.std.fill_(1e-3)  # accelerations of ~1 mm / frame^2, as in the data
    return sim, hist, pose_hist, pose0, task


def central_difference(f, x, idx):
    d = torch.zeros_like(x)
    d[idx] = EPS
    with torch.no_grad():
        return float((f(x + d) - f(x - d)) / (2 * EPS))


def assert_matches(grad, fd):
    grad, fd = np.asarray(grad), np.asarray(fd)
    scale = np.abs(fd).max()
    assert scale > 0
    np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=1e-5 * scale)


def test_advance_gradients_match_finite_differences():
    sim, hist, pose_hist, pose0, task = model_sim()
    rng = np.random.default_rng(3)
    hist = hist + torch.tensor(rng.normal(scale=3e-4, size=hist.shape))  # moving particles: velocities in the features
    control = pose0.clone()
    control[:3] += torch.tensor([0.001, -0.002, 0.0015])
    w = torch.tensor(rng.normal(size=(hist.shape[1], 3)))

    def loss(h, c):
        x, _ = advance(sim.model, sim.settings, sim.meshes, h, pose_hist, c[None])
        return (w * x[-1]).sum()

    h = hist.clone().requires_grad_(True)
    c = control.clone().requires_grad_(True)
    gh, gc = torch.autograd.grad(loss(h, c), (h, c))
    idx_c = [0, 1, 2, 3, 4, 6]  # translation and rotation of the control pose
    fd_c = [central_difference(lambda cc: loss(hist, cc), control, i) for i in idx_c]
    assert_matches(gc.numpy()[idx_c], fd_c)
    # The newest two frames also enter the integrator directly; the older ones only through the network.
    idx_h = [(5, 0, 0), (5, 7, 2), (4, 3, 1), (2, 11, 2), (0, 5, 0)]
    fd_h = [central_difference(lambda hh: loss(hh, control), hist, i) for i in idx_h]
    assert_matches([float(gh[i]) for i in idx_h], fd_h)
    assert min(abs(f) for f in fd_h[3:]) > 0  # the old frames' share is the model's, and it is there


@pytest.mark.parametrize("checkpointing", [pytest.param(True, marks=pytest.mark.slow), False])
def test_multi_step_cost_gradient_flows_through_the_model(checkpointing):
    sim, hist, pose_hist, pose0, task = model_sim()
    assert task.target == task.pivot  # the attractor stays put as the jug tilts
    settings = MPCSettings(smooth=0.0, tilt_weight=0.0, checkpointing=checkpointing)
    others = pose0.expand(4, 1, 7).clone()
    zero = torch.zeros((), dtype=torch.float64)
    alpha0 = torch.tensor([0.01, -0.004, 0.006, 0.002], dtype=torch.float64)

    def cost(a, h):
        return rollout_cost(sim, h, pose_hist, others, pose0, task, a, zero, zero, 1, settings)[0]

    a = alpha0.clone().requires_grad_(True)
    h = hist.clone().requires_grad_(True)
    ga, gh = torch.autograd.grad(cost(a, h), (a, h))
    assert_matches(ga.numpy(), [central_difference(lambda aa: cost(aa, hist), alpha0, i) for i in range(4)])
    idx_h = [(5, 0, 2), (5, 13, 0), (3, 21, 1), (0, 40, 2)]
    assert_matches([float(gh[i]) for i in idx_h], [central_difference(lambda hh: cost(alpha0, hh), hist, i) for i in idx_h])
