"""Motion generators: pose trajectories ``[T, 7]`` for kinematic bodies.

Every motion is a function ``motion(pose0, frames, dt, **params) -> [T, 7]`` registered by
name in :data:`MOTIONS`, so scene files select one with ``motion: {type: NAME, ...params}``.
Frame 0 of every trajectory is ``pose0``. Velocity profiles are smoothed so that accelerations
stay physical (no jumps in velocity).
"""

from __future__ import annotations

import inspect
from typing import Callable

import numpy as np

from fluidmanip.errors import ConfigError
from fluidmanip.geometry import pose

MOTIONS: dict[str, Callable[..., np.ndarray]] = {}


def register_motion(name: str):
    def wrap(fn):
        MOTIONS[name] = fn
        return fn

    return wrap


def make_motion(spec: dict, pose0: np.ndarray, frames: int, dt: float) -> np.ndarray:
    """Trajectory from a config mapping ``{type: NAME, **params}``; bad names or keys raise ConfigError."""
    spec = dict(spec)
    kind = spec.pop("type", None)
    if kind not in MOTIONS:
        raise ConfigError(f"motion type {kind!r} is unknown; choose one of {', '.join(sorted(MOTIONS))}")
    fn = MOTIONS[kind]
    allowed = [p for p in inspect.signature(fn).parameters if p not in ("pose0", "frames", "dt")]
    unknown = sorted(set(spec) - set(allowed))
    if unknown:
        raise ConfigError(f"motion {kind!r}: unknown parameter(s) {', '.join(unknown)}; valid: {', '.join(allowed)}")
    try:
        return fn(np.asarray(pose0, dtype=np.float64), frames, dt, **spec)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"motion {kind!r}: {exc}") from None


def smooth(signal: np.ndarray, frames: int) -> np.ndarray:
    """Moving average over ``frames`` frames along axis 0 (edge-padded); ``frames <= 1`` is identity."""
    if frames <= 1:
        return signal
    k = np.ones(frames) / frames
    pad = frames // 2
    padded = np.concatenate([np.repeat(signal[:1], pad, 0), signal, np.repeat(signal[-1:], frames - 1 - pad, 0)], 0)
    out = np.empty_like(signal)
    for c in range(signal.shape[1]):
        out[:, c] = np.convolve(padded[:, c], k, mode="valid")
    return out


def integrate_velocities(pose0: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float, pivot=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Poses ``[T, 7]`` of a body whose ``pivot`` (body frame) moves with ``v[t]`` and which turns with world ``w[t]``.

    ``v`` and ``w`` are ``[T, 3]``; entry ``t`` acts between frames ``t - 1`` and ``t`` (entry 0 is unused).
    """
    frames = len(v)
    out = np.empty((frames, 7))
    out[0] = pose0
    pivot = np.asarray(pivot, dtype=np.float64)
    for t in range(1, frames):
        prev = out[t - 1]
        c = pose.apply(prev, pivot)
        dq = pose.quat_from_rotvec(w[t] * dt)
        q = pose.quat_normalize(pose.quat_mul(dq, prev[3:]))
        c_new = c + v[t] * dt
        out[t, :3] = c_new - pose.quat_rotate(q, pivot)
        out[t, 3:] = q
    return out


def min_jerk(s: np.ndarray) -> np.ndarray:
    """The minimum-jerk blend ``10 s^3 - 15 s^4 + 6 s^5`` of ``s`` in [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


@register_motion("static")
def static(pose0, frames, dt):
    """The body stays at ``pose0``."""
    return np.repeat(pose0[None], frames, axis=0)


@register_motion("keyframes")
def keyframes(pose0, frames, dt, keys: list, pivot=(0.0, 0.0, 0.0)):
    """Minimum-jerk motion through ``keys``: a list of ``[frame, [x, y, z], [rx, ry, rz]]``.

    Positions are world positions of the body's ``pivot``; rotations are rotation vectors (rad)
    of the world orientation. Before the first key the body rests at ``pose0``; after the last it
    holds. Keys at or past ``frames`` are allowed and the motion is cut at the episode's end: frame t
    depends on the keys alone, so a shorter episode is the first frames of a longer one (as for
    every other motion), and a family's scripted motion fits any requested length.
    """
    pivot = np.asarray(pivot, dtype=np.float64)
    knots = [(0, pose.apply(pose0, pivot), pose0[3:])]
    for key in keys:
        f, pos, rot = key
        if int(f) <= knots[-1][0]:
            raise ValueError(f"key frames must be positive and increase, got {f} after {knots[-1][0]}")
        knots.append((int(f), np.asarray(pos, dtype=np.float64), pose.quat_from_rotvec(np.asarray(rot, dtype=np.float64))))
    out = np.empty((frames, 7))
    for t in range(frames):
        k = max(i for i, kn in enumerate(knots) if kn[0] <= t)
        if k == len(knots) - 1:
            c, q = knots[k][1], knots[k][2]
        else:
            (f0, c0, q0), (f1, c1, q1) = knots[k], knots[k + 1]
            s = min_jerk(np.asarray((t - f0) / (f1 - f0)))
            c = c0 + (c1 - c0) * s
            q = pose.slerp(q0, q1, s)
        out[t, 3:] = q
        out[t, :3] = c - pose.quat_rotate(q, pivot)
    return out


@register_motion("circle")
def circle(pose0, frames, dt, center=(0.0, 0.0), radius=0.03, speed=2.0, ramp=30, start_frame=0):
    """Translate the body's origin around a horizontal circle (stirring).

    ``center`` is the circle centre (x, y) in metres, ``speed`` the angular rate (rad/s) reached
    after ``ramp`` frames. The body keeps its orientation; it first glides onto the circle.
    """
    t = np.arange(frames)
    rate = speed * min_jerk(np.asarray((t - start_frame) / max(ramp, 1)))
    phase = np.cumsum(rate) * dt
    start = np.arctan2(pose0[1] - center[1], pose0[0] - center[0])
    r0 = np.hypot(pose0[0] - center[0], pose0[1] - center[1])
    r = r0 + (radius - r0) * min_jerk(np.asarray((t - start_frame) / max(ramp, 1)))
    out = np.repeat(pose0[None], frames, axis=0)
    out[:, 0] = center[0] + r * np.cos(start + phase)
    out[:, 1] = center[1] + r * np.sin(start + phase)
    return out


@register_motion("spin")
def spin(pose0, frames, dt, axis=(0.0, 0.0, 1.0), speed=3.0, ramp=60, pivot=(0.0, 0.0, 0.0)):
    """Spin about the body-frame ``axis`` through body point ``pivot`` at ``speed`` rad/s, ramped up over ``ramp`` frames."""
    axis_w = pose.quat_rotate(pose0[3:], np.asarray(axis, dtype=np.float64))
    axis_w /= np.linalg.norm(axis_w)
    t = np.arange(frames)
    rate = speed * min_jerk(np.asarray(t / max(ramp, 1)))
    w = rate[:, None] * axis_w[None]
    return integrate_velocities(pose0, np.zeros((frames, 3)), w, dt, pivot)


@register_motion("tilt")
def tilt(pose0, frames, dt, axis=(1.0, 0.0, 0.0), angle=2.0, speed=1.0, hold=60, return_speed=0.0, start_frame=10,
         pivot=(0.0, 0.0, 0.0), ramp=12):
    """Rotate about the world ``axis`` through body point ``pivot`` by ``angle`` rad at ``speed`` rad/s,
    hold for ``hold`` frames, then turn back at ``return_speed`` (0: stay tilted). Rates ramp over ``ramp`` frames."""
    rate = np.zeros(frames)
    f_rot = int(round(abs(angle) / max(abs(speed), 1e-6) / dt))
    a = start_frame
    rate[a:a + f_rot] = np.sign(angle) * abs(speed)
    if return_speed > 0:
        b = a + f_rot + hold
        f_back = int(round(abs(angle) / return_speed / dt))
        rate[b:b + f_back] = -np.sign(angle) * return_speed
    # Smoothing conserves the integral, hence the total angle.
    rate = smooth(rate[:, None], ramp)[:, 0]
    axis_w = np.asarray(axis, dtype=np.float64)
    axis_w = axis_w / np.linalg.norm(axis_w)
    return integrate_velocities(pose0, np.zeros((frames, 3)), rate[:, None] * axis_w[None], dt, pivot)


def noise_bursts(frames: int, seed: int, bursts: int = 3, linear: float = 0.3, angular: float = 2.0, length: int = 8):
    """Abrupt jerks: ``bursts`` short random velocity pulses (``length`` frames, up to ``linear`` m/s and
    ``angular`` rad/s per axis), drawn from ``seed``. Returns ``(v [T, 3], w [T, 3])`` to add to a motion."""
    rng = np.random.default_rng(seed)
    v = np.zeros((frames, 3))
    w = np.zeros((frames, 3))
    for _ in range(bursts):
        a = int(rng.integers(0, max(frames - length, 1)))
        n = int(rng.integers(max(length // 2, 1), length + 1))
        v[a:a + n] += rng.uniform(-linear, linear, 3)
        w[a:a + n] += rng.uniform(-angular, angular, 3)
    return v, w


@register_motion("velocities")
def velocities(pose0, frames, dt, linear: list = (), angular: list = (), pivot=(0.0, 0.0, 0.0), smoothing=12,
               noise: dict | None = None):
    """Piecewise-constant velocities: ``linear`` / ``angular`` are lists of ``[start_frame, [vx, vy, vz]]`` (m/s, rad/s, world),
    each holding until the next entry, smoothed over ``smoothing`` frames; entries past ``frames`` are cut off.
    ``noise`` adds :func:`noise_bursts` (its keys: seed, bursts, linear, angular, length), smoothed over a quarter
    of ``smoothing`` so they stay abrupt; the bursts are drawn within the episode's ``frames``."""
    # The tables are filled past the episode's end before smoothing, so the last frames see a coming change as
    # a longer episode would: a shorter episode is the first frames of a longer one (cut, not squeezed).
    n = frames + max(int(smoothing), 1)
    v = np.zeros((n, 3))
    w = np.zeros((n, 3))
    for table, arr in ((linear, v), (angular, w)):
        table = sorted(table, key=lambda e: e[0])
        for k, (f, vec) in enumerate(table):
            end = table[k + 1][0] if k + 1 < len(table) else n
            arr[int(f):int(end)] = vec
    v, w = smooth(v, smoothing)[:frames], smooth(w, smoothing)[:frames]
    if noise:
        nv, nw = noise_bursts(frames, **noise)
        v = v + smooth(nv, max(smoothing // 4, 1))
        w = w + smooth(nw, max(smoothing // 4, 1))
    return integrate_velocities(pose0, v, w, dt, pivot)


@register_motion("trajectory")
def trajectory(pose0, frames, dt, poses: list):
    """Explicit poses, one ``[px, py, pz, qx, qy, qz, qw]`` per frame (the last is held if there are fewer)."""
    arr = np.asarray(poses, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 7 or len(arr) == 0:
        raise ValueError("poses must be a list of [px, py, pz, qx, qy, qz, qw]")
    out = np.repeat(arr[-1:], frames, axis=0)
    out[:min(frames, len(arr))] = arr[:frames]
    out[:, 3:] = pose.quat_normalize(out[:, 3:])
    return out
