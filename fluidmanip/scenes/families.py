"""Scene families: seeded generators of :class:`SceneConfig` episodes.

Training families (Vase jug + Martini cup + floor, as the paper's §4.1): ``translation``,
``rotation``, ``fullbody``. Evaluation families: ``wine_beaker`` and ``martini_bottle`` (novel
shapes, rotation motion), ``teapot``, ``stirring``, ``scooping``, ``two_jugs``, ``cement_mixer``
and ``fast_rotation``. Every generator is ``fn(rng, spacing) -> SceneConfig``; particle counts
are given at the 6 mm reference spacing and scale with ``(0.006 / spacing)^3``.

World frame: z up, the floor's top face at z = 0. Jugs are yawed so that their body +x (the
spout side) faces the cup, and tilt about the rim point on that side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable

import numpy as np

from fluidmanip.errors import ConfigError
from fluidmanip.scenes.scene_config import FillConfig, ObjectConfig, SceneConfig, resolve_mesh

REFERENCE_SPACING = 0.006
NOISE_FRACTION = 0.3  # share of training episodes with random jerks in the jug's motion


@dataclass(frozen=True)
class Family:
    name: str
    description: str
    generate: Callable[[np.random.Generator, float], SceneConfig]


FAMILIES: dict[str, Family] = {}


def family(name: str, description: str):
    def wrap(fn):
        FAMILIES[name] = Family(name, description, fn)
        return fn

    return wrap


def get_family(name: str) -> Family:
    if name not in FAMILIES:
        raise ConfigError(f"unknown scene {name!r}; choose one of {', '.join(FAMILIES)} or pass a scene YAML file")
    return FAMILIES[name]


@lru_cache(maxsize=None)
def dims(mesh: str) -> tuple[float, float, float, float]:
    """(max |x|, max |y|, z_min, z_max) of a catalog mesh's body-frame bounds."""
    b = np.asarray(resolve_mesh(mesh).bounds)
    return float(np.abs(b[:, 0]).max()), float(np.abs(b[:, 1]).max()), float(b[0, 2]), float(b[1, 2])


def count(n: int, spacing: float) -> int:
    return int(round(n * (REFERENCE_SPACING / spacing) ** 3))


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def floor() -> ObjectConfig:
    return ObjectConfig(name="floor", mesh="floor", plane=True)


def pour_layout(rng, jug: str, cup: str, name: str = "jug"):
    """Cup at a random place; jug above the cup's rim height, spout facing it, rim point over the bowl.

    Returns ``(jug ObjectConfig without motion, cup ObjectConfig, direction to the cup [3], pivot body [3])``.
    """
    jr, _, _, jh = dims(jug)
    cr, _, _, ch = dims(cup)
    phi = rng.uniform(0.0, 2.0 * np.pi)
    d = np.array([np.cos(phi), np.sin(phi), 0.0])
    jug_xy = rng.uniform(-0.05, 0.05, 2)
    gap = rng.uniform(0.1, 0.6) * cr
    cup_xy = jug_xy + d[:2] * (jr + gap)
    jug_z = ch + rng.uniform(0.02, 0.07)
    jug_obj = ObjectConfig(name=name, mesh=jug, kinematic=True, position=(float(jug_xy[0]), float(jug_xy[1]), float(jug_z)),
                           rotation=(0.0, 0.0, float(phi)))
    cup_obj = ObjectConfig(name="cup", mesh=cup, position=(float(cup_xy[0]), float(cup_xy[1]), 0.0))
    return jug_obj, cup_obj, d, (jr, 0.0, jh)


def _noise(rng) -> dict | None:
    if rng.random() >= NOISE_FRACTION:
        return None
    return {"seed": int(rng.integers(2**31)), "bursts": int(rng.integers(2, 6)), "linear": 0.25, "angular": 2.0, "length": 8}


def _tilt_table(rng, axis: np.ndarray, speed: tuple[float, float], angle: tuple[float, float], frames: int) -> list:
    """Angular-velocity table: tilt by a random angle, hold, and (half the time) tilt back."""
    w = rng.uniform(*speed)
    theta = rng.uniform(*angle)
    start = int(rng.integers(5, 40))
    f_rot = max(int(round(theta / w * 60.0)), 1)
    table = [[0, [0.0, 0.0, 0.0]], [start, (axis * w).tolist()], [start + f_rot, [0.0, 0.0, 0.0]]]
    if rng.random() < 0.5:
        back = start + f_rot + int(rng.integers(30, 150))
        if back < frames - 10:
            wb = rng.uniform(0.5, 1.5)
            table += [[back, (-axis * wb).tolist()], [back + max(int(round(theta / wb * 60.0)), 1), [0.0, 0.0, 0.0]]]
    return table


def _rotation(rng, spacing, jug="vase", cup="martini", name="rotation", speed=(0.8, 2.5), angle=(1.7, 2.6),
              particles=1000, frames=415, pour_share=0.5):
    jug_obj, cup_obj, d, pivot = pour_layout(rng, jug, cup)
    pour = rng.random() < pour_share
    if pour:
        toward = d
    else:  # any horizontal direction at least 60 degrees away from the cup
        a = rng.uniform(np.pi / 3, 5 * np.pi / 3)
        toward = np.array([np.cos(a) * d[0] - np.sin(a) * d[1], np.sin(a) * d[0] + np.cos(a) * d[1], 0.0])
    axis = unit(np.cross([0.0, 0.0, 1.0], toward) + [0.0, 0.0, rng.uniform(-0.3, 0.3)])
    if not pour:
        # The spout side then no longer leads; tilt about the body origin's rim ring centre instead.
        pivot = (0.0, 0.0, pivot[2])
    motion = {"type": "velocities", "angular": _tilt_table(rng, axis, speed, angle, frames), "pivot": list(pivot),
              "smoothing": 12, "noise": _noise(rng)}
    jug_obj = ObjectConfig(**{**jug_obj.__dict__, "motion": motion})
    return SceneConfig(name=name, objects=(floor(), cup_obj, jug_obj), liquid=(FillConfig("jug", count(particles, spacing)),),
                       frames=frames, info={"family": name, "pour": bool(pour)})


@family("rotation", "Vase jug tilts about a random axis; half the episodes pour into the Martini cup, half spill")
def rotation(rng, spacing):
    return _rotation(rng, spacing)


@family("wine_beaker", "rotation motion with the Beaker jug (spout) and the curved Wine cup (novel shapes)")
def wine_beaker(rng, spacing):
    return _rotation(rng, spacing, jug="beaker", cup="wine", name="wine_beaker")


@family("martini_bottle", "rotation motion with the WineBottle jug (narrow neck) and the Martini cup (novel shape)")
def martini_bottle(rng, spacing):
    return _rotation(rng, spacing, jug="wine_bottle", cup="martini", name="martini_bottle", angle=(2.0, 2.8))


@family("teapot", "the Utah teapot pours through its spout into the Martini cup")
def teapot(rng, spacing):
    return _rotation(rng, spacing, jug="teapot", cup="martini", name="teapot", angle=(1.0, 1.6), speed=(0.6, 1.5),
                     particles=800, pour_share=1.0)


@family("fast_rotation", "Vase jug tilted 3-6x faster than in training (tunnelling test)")
def fast_rotation(rng, spacing):
    return _rotation(rng, spacing, name="fast_rotation", speed=(5.0, 12.0), pour_share=1.0)


def _segments(rng, start: np.ndarray, lo: np.ndarray, hi: np.ndarray, frames: int, speed: float, axes=(0, 1, 2)) -> list:
    """Piecewise-constant velocities along one random axis at a time, re-drawn every 20-80 frames, kept inside [lo, hi]."""
    table, pos, f = [], np.array(start, dtype=np.float64), 0
    while f < frames:
        n = int(rng.integers(20, 81))
        v = np.zeros(3)
        ax = int(rng.choice(axes))
        v[ax] = rng.uniform(-speed, speed)
        end = pos + v * n / 60.0
        if np.any(end < lo) or np.any(end > hi):
            v = -v
            end = pos + v * n / 60.0
            if np.any(end < lo) or np.any(end > hi):
                v, end = np.zeros(3), pos
        table.append([f, v.tolist()])
        pos, f = end, f + n
    return table


@family("translation", "upright Vase jug translates along x, y or z with random, re-drawn velocities")
def translation(rng, spacing, frames=415):
    jug_obj, cup_obj, d, _ = pour_layout(rng, "vase", "martini")
    _, _, _, ch = dims("martini")
    p0 = np.array(jug_obj.position)
    lo = np.array([p0[0] - 0.15, p0[1] - 0.15, ch + 0.01])
    hi = np.array([p0[0] + 0.15, p0[1] + 0.15, ch + 0.2])
    motion = {"type": "velocities", "linear": _segments(rng, p0, lo, hi, frames, 0.35), "smoothing": 12, "noise": _noise(rng)}
    jug_obj = ObjectConfig(**{**jug_obj.__dict__, "motion": motion})
    return SceneConfig(name="translation", objects=(floor(), cup_obj, jug_obj), liquid=(FillConfig("jug", count(1000, spacing)),),
                       frames=frames, info={"family": "translation"})


@family("fullbody", "Vase jug moves upward along a direction in the xy-plane while tilting with a random angular velocity")
def fullbody(rng, spacing, frames=415):
    jug_obj, cup_obj, d, pivot = pour_layout(rng, "vase", "martini")
    heading = rng.uniform(0, 2 * np.pi)
    vel = np.array([np.cos(heading), np.sin(heading), 0.0]) * rng.uniform(0.0, 0.12) + [0.0, 0.0, rng.uniform(0.02, 0.1)]
    axis = unit(np.cross([0.0, 0.0, 1.0], d if rng.random() < 0.5 else unit(rng.normal(size=3) * [1, 1, 0])) + [0, 0, rng.uniform(-0.3, 0.3)])
    stop = int(rng.integers(150, frames))
    motion = {"type": "velocities", "linear": [[0, vel.tolist()], [stop, [0.0, 0.0, 0.0]]],
              "angular": _tilt_table(rng, axis, (0.8, 2.5), (1.5, 2.6), frames), "pivot": list(pivot), "smoothing": 12,
              "noise": _noise(rng)}
    jug_obj = ObjectConfig(**{**jug_obj.__dict__, "motion": motion})
    return SceneConfig(name="fullbody", objects=(floor(), cup_obj, jug_obj), liquid=(FillConfig("jug", count(1000, spacing)),),
                       frames=frames, info={"family": "fullbody"})


def _pot_bottom() -> float:
    """Height of the pot's inner bottom above its origin, measured from the mesh (ray down the axis)."""
    mesh = resolve_mesh("pot")
    _, _, _, top = dims("pot")
    hits, _, _ = mesh.ray.intersects_location([[0.0, 0.0, top + 0.01]], [[0.0, 0.0, -1.0]])
    return float(hits[:, 2].max()) if len(hits) else 0.005


@family("stirring", "a stick stirs ~2.1K particles in the pot along a circle")
def stirring(rng, spacing, frames=415):
    bottom = _pot_bottom()
    r = rng.uniform(0.02, 0.035)
    speed = rng.uniform(1.5, 4.0) * rng.choice([-1.0, 1.0])
    stick = ObjectConfig(name="stick", mesh="stick", kinematic=True, position=(0.0, 0.0, bottom + 0.01),
                         motion={"type": "circle", "center": [0.0, 0.0], "radius": float(r), "speed": float(speed), "ramp": 40})
    pot = ObjectConfig(name="pot", mesh="pot")
    return SceneConfig(name="stirring", objects=(floor(), pot, stick), liquid=(FillConfig("pot", count(2100, spacing)),),
                       frames=frames, info={"family": "stirring"})


@family("scooping", "a ladle dips into the pot, scoops, lifts and carries the liquid sideways")
def scooping(rng, spacing, frames=415):
    bottom = _pot_bottom()
    pr, _, _, ph = dims("pot")
    ladle = resolve_mesh("ladle")
    b = np.asarray(ladle.bounds)
    side = 1.0 if b[1, 0] > -b[0, 0] else -1.0  # the handle's side; the bowl sits on the other
    bowl_r = float(min(-b[0, 2], abs(b[0, 0] if side > 0 else b[1, 0])))
    x0 = -side * rng.uniform(0.0, 0.015)
    dip = bottom + bowl_r + 0.004
    tilt = [0.0, side * rng.uniform(0.3, 0.6), 0.0]
    keys = [
        [int(rng.integers(30, 50)), [x0, 0.0, dip], tilt],
        [int(rng.integers(90, 110)), [x0 + side * 0.015, 0.0, dip], [0.0, 0.0, 0.0]],
        [int(rng.integers(170, 190)), [x0, 0.0, ph + bowl_r + 0.03], [0.0, 0.0, 0.0]],
        [int(rng.integers(260, 290)), [x0 - side * rng.uniform(0.12, 0.18), 0.0, ph + bowl_r + 0.05], [0.0, 0.0, 0.0]],
    ]
    ladle_obj = ObjectConfig(name="ladle", mesh="ladle", kinematic=True, position=(x0, 0.0, ph + bowl_r + 0.03),
                             motion={"type": "keyframes", "keys": keys})
    return SceneConfig(name="scooping", objects=(floor(), ObjectConfig(name="pot", mesh="pot"), ladle_obj),
                       liquid=(FillConfig("pot", count(2100, spacing)),), frames=frames, info={"family": "scooping"})


@family("two_jugs", "two Vase jugs on opposite sides of the Martini cup pour at once, independently controlled")
def two_jugs(rng, spacing, frames=415):
    jug_a, cup_obj, d, pivot = pour_layout(rng, "vase", "martini", name="jug_a")
    jr, _, _, _ = dims("vase")
    cr, _, _, _ = dims("martini")
    # Both rims well apart over the bowl, so the tilting jugs do not swing into each other.
    cup_xy = np.array(cup_obj.position[:2])
    a_xy = cup_xy - d[:2] * (jr + 0.6 * cr)
    jug_a = ObjectConfig(**{**jug_a.__dict__, "position": (float(a_xy[0]), float(a_xy[1]), jug_a.position[2])})
    b_xy = cup_xy + d[:2] * (jr + 0.6 * cr)
    phi_b = float(np.arctan2(-d[1], -d[0]))
    jug_b = ObjectConfig(name="jug_b", mesh="vase", kinematic=True, position=(float(b_xy[0]), float(b_xy[1]), jug_a.position[2] + rng.uniform(-0.02, 0.02)),
                         rotation=(0.0, 0.0, phi_b))
    objs = []
    for obj, toward in ((jug_a, d), (jug_b, -d)):
        axis = unit(np.cross([0.0, 0.0, 1.0], toward))
        motion = {"type": "velocities", "angular": _tilt_table(rng, axis, (0.8, 2.0), (1.8, 2.5), frames), "pivot": list(pivot), "smoothing": 12}
        objs.append(ObjectConfig(**{**obj.__dict__, "motion": motion}))
    return SceneConfig(name="two_jugs", objects=(floor(), cup_obj, *objs),
                       liquid=(FillConfig("jug_a", count(1000, spacing)), FillConfig("jug_b", count(1000, spacing))),
                       frames=frames, info={"family": "two_jugs"})


@family("cement_mixer", "liquid in a closed drum spinning about its horizontal axis (shear-driven flow)")
def cement_mixer(rng, spacing, frames=415):
    rad, _, z0, z1 = dims("drum")
    length = z1 - z0
    # 4-10 rad/s spans the regimes: a pool sloshing against the rising wall at the low end, the liquid
    # carried round with the wall at the high end (omega^2 r passes g near 11.8 rad/s for r = 7 cm,
    # but a no-slip wall already drags it up earlier).
    speed = rng.uniform(4.0, 10.0) * rng.choice([-1.0, 1.0])
    drum = ObjectConfig(name="drum", mesh="drum", kinematic=True, position=(0.0, length / 2, rad + 0.02),
                        rotation=(np.pi / 2, 0.0, 0.0),
                        motion={"type": "spin", "axis": [0.0, 0.0, 1.0], "speed": float(speed), "ramp": 60})
    return SceneConfig(name="cement_mixer", objects=(floor(), drum), liquid=(FillConfig("drum", count(1000, spacing)),),
                       frames=frames, wall_friction=math.inf, viscosity=0.1,
                       info={"family": "cement_mixer", "spin": float(speed)})


def generate_config(name: str, seed: int, episode: int, spacing: float = REFERENCE_SPACING) -> SceneConfig:
    """Episode ``episode`` of family ``name``: reproducible from ``(seed, episode)`` alone."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, episode]))
    cfg = get_family(name).generate(rng, spacing)
    return SceneConfig(**{**cfg.__dict__, "info": {**cfg.info, "seed": seed, "episode": episode}})
