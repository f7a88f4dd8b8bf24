"""Gradient-based MPC pouring through the learned simulator (the paper's §4.5, with a fix for overfilling).

The jug starts upright next to the cup; the control is its rotational acceleration about one world
axis (through a pivot on its rim) per frame. Every ``replan`` frames, Adam optimises the next
``horizon`` accelerations by back-propagating a two-stage cost through a rollout of the learned
model (activation checkpointing per step keeps memory flat in the horizon), then the first
``replan`` of them are applied.

* Stage 1: mean squared distance of all particles to a target point on the jug's rim nearest the
  cup, which tilts the jug until liquid flows.
  Over a short horizon its gradient points the wrong way: a jug that starts to tilt first leaves
  its liquid behind (it sloshes away from the rim), so from rest the plan tilts away from the cup
  and wastes the first ~90 frames. A tilt-progress term (``tilt_weight``: cost per radian short of
  ``max_angle``) makes the descent direction "tilt toward the cup" from the first plan.
* Stage 2: the squared tilt angle, which brings the jug back upright.

The paper switches stages once the measured fill level reaches the target, and overfills at high
targets because liquid keeps flowing while the jug returns. With ``predict_outflow`` the switch
happens earlier: at every replanning the model rolls out "return upright now" over the horizon
and stage 2 starts as soon as that predicted final fill reaches the target. That prediction runs
without gradients, so it looks further ahead (``outflow_horizon``) than the optimised horizon: liquid
already in flight, or still leaving the returning jug, lands inside it. In closed loop the model's
outflow forecasts are also checked against what the plant did: after every applied segment the
model forecasts that segment from the same measured start, and the predicted remaining outflow is
scaled by the measured / forecast ratio of the flow over the last few segments (``calibrate``,
``gain_window``; the model's bias changes as the stream develops, so recent segments say more).
Stage 2 starts from the return manoeuvre the forecast assumed (``return_profile``), so the return
that is flown is the one whose outflow was predicted. Forecasts count arrivals in the cup
(``in_cup_fn``) rather than the cup's predicted content: the learned model lets liquid already in
the cup jitter out over its rim, which the plant does not.

Replanning every ``replan`` frames makes the switch coarse: at the peak of a pour, waiting one more
segment before returning can add a fifth of the cup. So when the forecast says "not yet" but at the
rate it grew since the previous replanning (or at least the rate the fill itself rose) it would
reach the target within the next segment, the switch is scheduled inside that segment, at the frame
where the forecast is expected to reach it, and the plan is cut there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Callable

import numpy as np
import torch
from torch.utils.checkpoint import checkpoint

from fluidmanip.geometry import torch_pose
from fluidmanip.simulator import LearnedSimulator, advance


@dataclass(frozen=True)
class PourTask:
    """Geometry of the pouring task (world frame, metres, radians)."""

    jug: int  # index of the jug among the scene's objects
    cup: int  # index of the cup
    axis: tuple[float, float, float]  # world rotation axis (tilting the jug's top toward the cup is positive)
    pivot: tuple[float, float, float]  # body-frame rotation pivot on the jug (its rim point nearest the cup)
    target: tuple[float, float, float]  # body-frame stage-1 attractor (the same rim point)
    fill: float  # target fill level, fraction of the cup's cavity


@dataclass
class MPCSettings:
    horizon: int = 30  # frames planned ahead
    replan: int = 5  # frames applied per plan
    iterations: int = 8  # Adam steps per plan
    lr: float = 4e-3  # Adam step on the accelerations (rad / frame^2)
    init_scale: float = 1e-3  # random initial accelerations (rad / frame^2)
    max_angle: float = 2.6  # tilt is clamped to [-0.2, max_angle] rad
    max_rate: float = 0.02  # smooth limit on the tilt rate (rad / frame; 1.2 rad/s at 60 fps, inside the training range)
    smooth: float = 1e2  # weight of the squared accelerations (keeps motions smooth)
    predict_outflow: bool = True  # switch to stage 2 when the predicted final fill reaches the target
    tilt_weight: float = 0.01  # stage 1: cost per rad (per frame) of tilt short of max_angle; 0 = the paper's cost alone
    calibrate: bool = True  # closed loop: scale the predicted outflow by measured / forecast flow
    gain_window: int = 3  # segments with flow pooled for the calibration gain (0 = all since the start)
    gain_range: tuple[float, float] = (0.2, 5.0)  # clip of the calibration gain
    split_switch: bool = True  # with predict_outflow: switch inside a segment where the growing forecast reaches the target
    return_rate: float | None = None  # stage-2 tilt-rate limit (rad / frame); None = max_rate
    outflow_horizon: int = 20  # frames of the gradient-free "return upright now" prediction (liquid in flight lands)
    seed: int = 0
    checkpointing: bool = True  # activation checkpointing per step

    def __post_init__(self):
        for name in ("horizon", "replan", "iterations"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")


def tilt_poses(pose0: torch.Tensor, task: PourTask, theta: torch.Tensor) -> torch.Tensor:
    """Jug poses ``[H, 7]`` tilted by ``theta`` ``[H]`` about ``task.axis`` through the pivot."""
    axis = torch.as_tensor(task.axis, dtype=theta.dtype, device=theta.device)
    axis = axis / torch.linalg.norm(axis)
    pivot_b = torch.as_tensor(task.pivot, dtype=theta.dtype, device=theta.device)
    c = torch_pose.apply(pose0, pivot_b)
    q = torch_pose.quat_mul(torch_pose.quat_from_rotvec(axis * theta[:, None]), pose0[3:].expand(theta.shape[0], 4))
    p = c - torch_pose.quat_rotate(q, pivot_b.expand(theta.shape[0], 3))
    return torch.cat([p, q], -1)


def integrate_angles(alpha: torch.Tensor, theta0: torch.Tensor, omega0: torch.Tensor, max_angle: float,
                     max_rate: float = float("inf")):
    """Angles ``[H]`` (rad) and raw rates ``[H]`` from accelerations ``[H]`` (rad / frame^2).

    The applied rate is ``max_rate * tanh(raw / max_rate)``: a smooth actuator limit that keeps a
    gradient when saturated (a hard clip would leave stage 2 unable to turn a saturated tilt back).
    """
    omega = omega0 + torch.cumsum(alpha, 0)
    rate = omega if max_rate == float("inf") else max_rate * torch.tanh(omega / max_rate)
    theta = theta0 + torch.cumsum(rate, 0)
    return theta.clamp(-0.2, max_angle), omega


def rate_limit(settings: MPCSettings, stage: int) -> float:
    """The tilt-rate limit of a stage (rad / frame)."""
    return settings.max_rate if stage == 1 or settings.return_rate is None else settings.return_rate


def calibration_gain(pred: list[float], meas: list[float], window: int, lo: float, hi: float) -> float:
    """Measured / forecast flow over the last ``window`` segments that had flow in either (0 = all); 1 without data."""
    pairs = [(p, m) for p, m in zip(pred, meas) if p > 0.0 or m > 0.0]
    if window > 0:
        pairs = pairs[-window:]
    fp, fm = sum(p for p, _ in pairs), sum(m for _, m in pairs)
    return float(np.clip(fm / fp, lo, hi)) if fp > 0.01 else 1.0


def return_profile(theta: torch.Tensor, omega: torch.Tensor, settings: MPCSettings) -> torch.Tensor:
    """Accelerations ``[n_back + outflow_horizon]`` that turn the jug from ``theta`` (rate ``omega``) back upright at
    80 % of the stage-2 rate limit and then hold it."""
    r2 = rate_limit(settings, 2)
    if r2 == float("inf"):
        rate = raw = 0.16
    else:  # the raw rate whose tanh-limited value is 80 % of the limit
        rate, raw = 0.8 * r2, r2 * float(np.arctanh(0.8))
    n_back = max(int(np.ceil(float(theta) / rate)), 1)
    back = torch.zeros(n_back + max(settings.outflow_horizon, 1), dtype=theta.dtype, device=theta.device)
    back[0] = -raw - omega
    back[n_back] = raw
    return back


def _first(x: torch.Tensor, n: int) -> torch.Tensor:
    """The first ``n`` entries of ``x``, zero-padded."""
    return torch.cat([x[:n], x.new_zeros(max(n - x.shape[0], 0))])


def _step(sim: LearnedSimulator, meshes, hist, pose_hist, control):
    return advance(sim.model, sim.settings, meshes, hist, pose_hist, control)


class Stage(IntEnum):
    """The two stages of a pour; each has its cost (:data:`STAGE_COSTS`)."""

    FILL = 1  # tilt toward the cup until the (forecast) fill reaches the target
    RETURN = 2  # bring the jug back upright


StageCost = Callable[..., torch.Tensor]
"""``cost(total, x, jug_pose, theta, target_world, settings) -> total``: adds one frame's term to ``total`` (the
particle positions ``x`` ``[N, 3]`` after the frame, the jug's pose ``[7]`` and tilt there, the stage-1 attractor)."""

STAGE_COSTS: dict[int, StageCost] = {}


def stage_cost(stage: Stage):
    """Register the per-frame cost of ``stage``: a new cost is one decorated function."""

    def register(fn: StageCost) -> StageCost:
        STAGE_COSTS[int(stage)] = fn
        return fn

    return register


@stage_cost(Stage.FILL)
def fill_cost(total, x, jug_pose, theta, target_world, settings: MPCSettings):
    """Mean squared distance of the liquid to the rim point nearest the cup, plus the tilt-progress term."""
    total = total + torch.mean(torch.sum((x - target_world) ** 2, -1))
    if settings.tilt_weight:
        total = total + settings.tilt_weight * (settings.max_angle - theta)
    return total


@stage_cost(Stage.RETURN)
def return_cost(total, x, jug_pose, theta, target_world, settings: MPCSettings):
    """The squared tilt: back upright."""
    return total + theta**2


def rollout_cost(sim: LearnedSimulator, hist: torch.Tensor, pose_hist: torch.Tensor, others: torch.Tensor, pose0: torch.Tensor,
                 task: PourTask, alpha: torch.Tensor, theta0, omega0, stage: int, settings: MPCSettings):
    """Cost of applying ``alpha`` ``[H]`` from the state (``hist`` ``[H+1, N, 3]``, ``pose_hist`` ``[H, Q, 7]``).

    ``others`` ``[H, Q, 7]`` holds every object's poses over the horizon (the jug's are replaced); the
    per-frame term is the stage's (:data:`STAGE_COSTS`). Returns ``(cost, final positions [N, 3])``.
    """
    theta, _ = integrate_angles(alpha, theta0, omega0, settings.max_angle, rate_limit(settings, stage))
    jug = tilt_poses(pose0, task, theta)
    target_b = torch.as_tensor(task.target, dtype=alpha.dtype, device=alpha.device)
    per_frame = STAGE_COSTS[int(stage)]
    cost = settings.smooth * torch.sum(alpha**2)
    for t in range(alpha.shape[0]):
        control = torch.cat([others[t, :task.jug], jug[t][None], others[t, task.jug + 1:]], 0)
        if settings.checkpointing and torch.is_grad_enabled():
            hist, pose_hist = checkpoint(lambda h, p, c: _step(sim, sim.meshes, h, p, c), hist, pose_hist, control,
                                         use_reentrant=False)
        else:
            hist, pose_hist = _step(sim, sim.meshes, hist, pose_hist, control)
        cost = per_frame(cost, hist[-1], jug[t], theta[t], torch_pose.apply(jug[t], target_b), settings)
    return cost, hist[-1]


@dataclass
class MPCResult:
    jug_poses: np.ndarray  # [T, 7] applied jug poses (frame 0 = start)
    angles: np.ndarray  # [T] tilt (rad)
    fill_model: np.ndarray  # [T] fill level measured in the learned rollout
    positions: np.ndarray  # [T, N, 3] the learned rollout
    stage_switch: int | None = None  # frame at which stage 2 began
    log: list = field(default_factory=list)


def _window(poses: torch.Tensor, start: int, length: int) -> torch.Tensor:
    """``length`` frames of ``poses`` ``[T, Q, 7]`` from ``start``, the last one held past the end."""
    w = poses[start:start + length] if start < poses.shape[0] else poses[-1:]
    if w.shape[0] < length:
        w = torch.cat([w, w[-1:].expand(length - w.shape[0], -1, -1)], 0)
    return w


class PourPlanner:
    """Receding-horizon MPC of one pour, as a cycle of named stages per replanning (:meth:`run`):

    1. :meth:`scheduled_switch` -- a switch scheduled inside the last segment falls due;
    2. :meth:`forecast` -- stage 1 with ``predict_outflow``: "return upright now" rolled out, the switch decided;
    3. :meth:`optimise` -- Adam on the horizon's accelerations through the learned model;
    4. :meth:`apply` -- the first frames of the plan applied (to the model, or to the ``plant``), recorded, and
       in closed loop the model's forecast of the same segment kept for calibration.

    The arguments are :func:`run_mpc`'s.
    """

    def __init__(self, sim: LearnedSimulator, hist0: torch.Tensor, poses: np.ndarray, task: PourTask, fill_fn,
                 settings: MPCSettings | None = None, plant=None, in_cup_fn=None, particle_fill: float | None = None):
        self.sim, self.task, self.fill_fn, self.plant = sim, task, fill_fn, plant
        self.in_cup_fn, self.particle_fill = in_cup_fn, particle_fill
        self.settings = settings = settings or MPCSettings()
        dev, dt = sim.device, sim.dtype
        self.h = h = hist0.shape[0] - 1
        self.poses = torch.as_tensor(poses, dtype=dt, device=dev)
        self.pose0 = self.poses[h - 1, task.jug].clone()
        self.hist = hist0.to(dev, dt)
        self.pose_hist = self.poses[:h].clone()
        gen = torch.Generator().manual_seed(settings.seed)
        self.alpha = (torch.randn(settings.horizon, generator=gen, dtype=dt) * settings.init_scale).to(dev)
        self.theta = torch.zeros((), dtype=dt, device=dev)
        self.omega = torch.zeros((), dtype=dt, device=dev)
        self.stage, self.switch = Stage.FILL, None
        self.seg_pred, self.seg_meas = [], []  # fill increase per applied segment: the model's one-segment forecast, measured
        self.switch_in = None  # frames of the current plan still to apply before stage 2 starts
        self.prev_forecast = None  # (frame, forecast final fill) at the previous replanning
        x0 = self.hist[-1].detach().cpu().numpy()
        self.out_pos, self.out_theta, self.out_fill = [x0], [0.0], [float(fill_fn(x0))]
        self.log = []

    def gained(self, x_start: torch.Tensor, x_end: torch.Tensor) -> float:
        """Fill added between two states of a forecast (arrivals in the cup when ``in_cup_fn`` is given)."""
        a, b = x_start.detach().cpu().numpy(), x_end.detach().cpu().numpy()
        if self.in_cup_fn is None:
            return float(self.fill_fn(b)) - float(self.fill_fn(a))
        return float(self.particle_fill) * float(np.sum(~self.in_cup_fn(a) & self.in_cup_fn(b)))

    def scheduled_switch(self, f0: int) -> None:
        """Start stage 2 when a switch scheduled inside the previous segment is due."""
        if self.switch_in == 0:
            self.stage, self.switch, self.switch_in = Stage.RETURN, f0, None
            self.alpha = _first(return_profile(self.theta, self.omega, self.settings), self.settings.horizon)

    def forecast(self, f0: int) -> dict:
        """Stage 1: where the fill ends if the jug returns upright now; switch (or schedule it) when that reaches the
        target. Returns the diagnostics logged for this replanning (empty when no forecast ran)."""
        st, task = self.settings, self.task
        if not (self.stage == Stage.FILL and st.predict_outflow and self.switch_in is None):
            return {}
        with torch.no_grad():
            # Return upright now, then hold; where does the fill end once the liquid in flight has
            # landed (``outflow_horizon`` more frames)?
            back = return_profile(self.theta, self.omega, st)
            n_h = back.shape[0]
            _, x_end = rollout_cost(self.sim, self.hist, self.pose_hist, _window(self.poses, self.h + f0, n_h), self.pose0, task,
                                    back, self.theta, self.omega, Stage.RETURN, st)
            now = self.out_fill[-1]
            calibrated = self.plant is not None and st.calibrate
            gain = calibration_gain(self.seg_pred, self.seg_meas, st.gain_window, *st.gain_range) if calibrated else 1.0
            # Calibrated, the forecast is trusted only once the plant has shown some flow to check it on.
            ready = not calibrated or sum(self.seg_meas) > 0.0
            final = now + gain * self.gained(self.hist[-1], x_end)
            # What waiting one more frame adds to the final fill: the forecast's growth per frame since the
            # previous replanning, and at least the fill's own rise per frame over the last segment.
            out_fill = self.out_fill
            last = len(out_fill) - 1 - min(st.replan, len(out_fill) - 1)
            flow_rate = (out_fill[-1] - out_fill[last]) / max(len(out_fill) - 1 - last, 1)
            growth = flow_rate
            if self.prev_forecast is not None and f0 > self.prev_forecast[0]:
                growth = max(growth, (final - self.prev_forecast[1]) / (f0 - self.prev_forecast[0]))
            self.prev_forecast = (f0, final)
            if ready and final >= task.fill:
                # Stage 2 starts from the return the forecast assumed, so what was forecast is what is done.
                self.stage, self.switch, self.alpha = Stage.RETURN, f0, _first(back, st.horizon)
            elif ready and st.split_switch and growth > 0.0 and final + st.replan * growth > task.fill:
                self.switch_in = max(int(np.ceil((task.fill - final) / growth)), 1)
            return {"gain": gain, "forecast_final": float(final), "growth": float(growth)}

    def optimise(self, others: torch.Tensor) -> float:
        """Adam on the horizon's accelerations; returns the last cost."""
        st = self.settings
        alpha = self.alpha.detach().requires_grad_(True)
        opt = torch.optim.Adam([alpha], lr=st.lr)
        for _ in range(st.iterations):
            cost, _ = rollout_cost(self.sim, self.hist, self.pose_hist, others, self.pose0, self.task, alpha, self.theta,
                                   self.omega, self.stage, st)
            opt.zero_grad()
            cost.backward()
            opt.step()
        self.alpha = alpha
        return float(cost.detach())

    def apply(self, others: torch.Tensor, k: int) -> None:
        """Apply the plan's first ``k`` frames and record them; shift the plan."""
        st, task, sim = self.settings, self.task, self.sim
        dev, dt = sim.device, sim.dtype
        with torch.no_grad():
            th, om = integrate_angles(self.alpha, self.theta, self.omega, st.max_angle, rate_limit(st, self.stage))
            jug = tilt_poses(self.pose0, task, th)
            seg_hist, seg_pose, seg_fill, seg_controls = self.hist, self.pose_hist, self.out_fill[-1], []
            seg_start = self.hist[-1]
            hist, pose_hist = self.hist, self.pose_hist
            for t in range(k):
                control = torch.cat([others[t, :task.jug], jug[t][None], others[t, task.jug + 1:]], 0)
                if self.plant is None:
                    hist, pose_hist = _step(sim, sim.meshes, hist, pose_hist, control)
                else:
                    seg_controls.append(control)
                    x = torch.as_tensor(np.asarray(self.plant(control.cpu().numpy())), dtype=dt, device=dev)
                    hist, pose_hist = torch.cat([hist[1:], x[None]], 0), torch.cat([pose_hist[1:], control[None]], 0)
                self.out_pos.append(hist[-1].cpu().numpy())
                self.out_theta.append(float(th[t]))
                self.out_fill.append(float(self.fill_fn(self.out_pos[-1])))
            self.hist, self.pose_hist = hist, pose_hist
            if seg_controls and self.stage == Stage.FILL and st.calibrate and st.predict_outflow:
                # What would the model have forecast for this segment from the same measured start?
                for control in seg_controls:
                    seg_hist, seg_pose = _step(sim, sim.meshes, seg_hist, seg_pose, control)
                self.seg_pred.append(max(self.gained(seg_start, seg_hist[-1]), 0.0))
                self.seg_meas.append(max(self.out_fill[-1] - seg_fill, 0.0))
            theta, omega = th[k - 1], om[k - 1]
            if float(theta) >= st.max_angle or float(theta) <= -0.2:
                omega = torch.zeros_like(omega)  # the jug stopped at its limit
            # Past saturation the raw rate would wind up and stage 2 would need many plans to unwind it.
            lim = rate_limit(st, self.stage)
            self.theta, self.omega = theta, omega.clamp(-1.5 * lim, 1.5 * lim)
            self.alpha = torch.cat([self.alpha[k:], torch.zeros(k, dtype=dt, device=dev)]).detach()

    def run(self, frames: int, progress: bool = False) -> MPCResult:
        """Plan and apply ``frames`` frames."""
        st = self.settings
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=frames, desc=f"mpc fill {self.task.fill:.2f}", unit="frame")
        f0 = 0
        while f0 < frames:
            others = _window(self.poses, self.h + f0, st.horizon)
            self.scheduled_switch(f0)
            diag = self.forecast(f0)
            cost = self.optimise(others)
            self.log.append({"frame": f0, "stage": int(self.stage), "cost": cost, **diag})
            k = min(st.replan, frames - f0, self.switch_in or st.replan)
            self.apply(others, k)
            if self.switch_in is not None:
                self.switch_in -= k
            if self.stage == Stage.FILL and not st.predict_outflow and self.out_fill[-1] >= self.task.fill:
                self.stage, self.switch = Stage.RETURN, f0 + k
            f0 += k
            if bar is not None:
                bar.update(k)
        if bar is not None:
            bar.close()
        angles = np.array(self.out_theta)
        jug_poses = tilt_poses(self.pose0, self.task, torch.as_tensor(angles, dtype=self.sim.dtype, device=self.sim.device))
        return MPCResult(jug_poses.cpu().numpy(), angles, np.array(self.out_fill), np.stack(self.out_pos), self.switch, self.log)


def run_mpc(sim: LearnedSimulator, hist0: torch.Tensor, poses: np.ndarray, task: PourTask, frames: int, fill_fn,
            settings: MPCSettings | None = None, progress: bool = False, plant=None, in_cup_fn=None,
            particle_fill: float | None = None) -> MPCResult:
    """Plan and apply ``frames`` frames of jug accelerations (:class:`PourPlanner`).

    Without ``plant`` the plan is applied to the learned model itself (the paper's setting: the
    result is checked afterwards by replaying the controls open-loop). With ``plant`` — a callable
    taking one frame's poses ``[Q, 7]`` and returning the positions ``[N, 3]`` it reaches (the
    ground truth) — the plan is applied there and every replanning starts from the measured state:
    closed-loop MPC, in which the model's errors no longer accumulate over the whole pour.

    Args:
        hist0: ``[H + 1, N, 3]`` initial position history (the liquid at rest in the upright jug).
        poses: ``[frames + H, Q, 7]`` poses of every object over time (the jug's entries are replaced).
        fill_fn: positions ``[N, 3]`` (numpy) -> fill fraction of the cup.
        in_cup_fn, particle_fill: positions ``[N, 3]`` -> ``[N]`` bool in the cup, and the fill one particle
            adds. With them, forecasts count only arrivals (particles outside the cup at the start and inside
            at the end): the learned model lets some of the liquid already in the cup jitter out over its
            rim, which would otherwise read as negative outflow and delay the switch.
    """
    return PourPlanner(sim, hist0, poses, task, fill_fn, settings, plant, in_cup_fn, particle_fill).run(frames, progress)


def open_loop(sim: LearnedSimulator, hist0: torch.Tensor, poses: np.ndarray, jug: int, jug_poses: np.ndarray) -> np.ndarray:
    """The learned model's rollout ``[T, N, 3]`` under the applied jug poses ``[T, 7]`` (frame 0 = start)."""
    dev, dt = sim.device, sim.dtype
    h = hist0.shape[0] - 1
    poses_t = torch.as_tensor(poses, dtype=dt, device=dev)
    hist, pose_hist = hist0.to(dev, dt), poses_t[:h].clone()
    out = [hist[-1].cpu().numpy()]
    with torch.no_grad():
        for t in range(1, len(jug_poses)):
            control = _window(poses_t, h + t - 1, 1)[0].clone()
            control[jug] = torch.as_tensor(jug_poses[t], dtype=dt, device=dev)
            hist, pose_hist = _step(sim, sim.meshes, hist, pose_hist, control)
            out.append(hist[-1].cpu().numpy())
    return np.stack(out)
