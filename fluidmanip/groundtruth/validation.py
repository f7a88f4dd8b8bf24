"""Validation of the ground truth against analytic laws and published experiments.

Each check builds its own small scene, runs the solver and returns plain numbers; the
benchmark ``benchmarks/groundtruth.py`` (and ``fluidmanip validate``) print them and write JSON
so that they are rerun after every solver change. The checks:

- :func:`incline`: one particle sliding down a 30 degree incline under the wall friction; its speed
  after 1 s against the analytic ``v(t) = g (sin(a) - mu cos(a)) / k (1 - exp(-k t))`` (a lone
  particle is film: ``mu = coulomb + film_coulomb``).
- :func:`dam_break`: the surge front of a collapsing column (width ``a``, height ``2a``) against
  Martin & Moyce (1952), Phil. Trans. R. Soc. A 244, 312-324, Fig. 3 (``n^2 = 2``, ``a = 2.25 in``).
- :func:`orifice`: a tank draining through a square hole in its bottom; discharge coefficient
  ``Cd = Q / (A sqrt(2 g H))`` and jet velocity coefficient ``Cv = v / sqrt(2 g H)`` against a sharp
  orifice's Cd ~ 0.61 and Cv ~ 0.97.
- :func:`rest`: a liquid at hydrostatic rest in a box: density and acceleration jitter.
- :func:`episode_start`: a catalog episode held at its first poses: sinking and jitter after settling.
- :func:`floor_film`: a cube of liquid released on a floor: how far it spreads, and whether it stops.

All lengths are metres, times seconds.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import trimesh

from fluidmanip.geometry import pose as pose_math
from fluidmanip.groundtruth.params import PBFParams
from fluidmanip.groundtruth.solver import PBFSolver, simulate
from fluidmanip.scenes.seeding import lattice
from fluidmanip.scenes.scene import ObjectType, Scene, SceneObject

G = 9.81

# Martin & Moyce (1952), Fig. 3, n^2 = 2, a = 2.25 in: T = t sqrt(2 g / a), Z = x / a (front position).
MARTIN_MOYCE_T = np.array([0.832, 1.219, 1.997, 2.547, 3.345, 4.034, 4.418, 5.091])
MARTIN_MOYCE_Z = np.array([1.217, 1.474, 2.292, 2.995, 4.134, 4.944, 5.881, 6.980])


def _body(name: str, mesh: trimesh.Trimesh, plane: bool = False) -> SceneObject:
    return SceneObject(name, name, np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.int32),
                       ObjectType.STATIONARY, plane)


def _still(frames: int, q: int, poses0: list[np.ndarray] | None = None) -> np.ndarray:
    poses = np.zeros((frames, q, 7))
    poses[..., 6] = 1.0
    if poses0 is not None:
        poses[:] = np.asarray(poses0)[None]
    return poses


def open_box(inner: tuple[float, float, float], wall: float, hole: float = 0.0, bottom: float | None = None) -> trimesh.Trimesh:
    """Open-topped box: cavity ``inner = (lx, ly, lz)`` from ``(0, 0, 0)`` to ``inner``, side walls ``wall``
    and bottom ``bottom`` (default ``wall``) thick, and an optional square hole of side ``hole`` through
    the bottom at the cavity's centre."""
    lx, ly, lz = inner
    bottom = wall if bottom is None else bottom
    outer = trimesh.creation.box([lx + 2 * wall, ly + 2 * wall, lz + bottom])
    outer.apply_translation([lx / 2, ly / 2, (lz - bottom) / 2])
    cavity = trimesh.creation.box([lx, ly, lz + wall])
    cavity.apply_translation([lx / 2, ly / 2, lz / 2 + wall / 2])
    parts = [cavity]
    if hole > 0:
        h = trimesh.creation.box([hole, hole, 4 * bottom])
        h.apply_translation([lx / 2, ly / 2, 0.0])
        parts.append(h)
    return trimesh.boolean.difference([outer, trimesh.boolean.union(parts, engine="manifold")], engine="manifold")


# ---------------------------------------------------------------------------------------------- incline
def incline(params: PBFParams, angle_deg: float = 30.0, seconds: float = 1.0) -> dict:
    """Speed of one particle sliding from rest down a plane inclined by ``angle_deg``, after ``seconds``."""
    a = math.radians(angle_deg)
    pose = pose_math.make_pose([0, 0, 0], pose_math.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), np.array(a)))
    floor = trimesh.creation.box([1.0, 1.0, 0.02])
    frames = int(round(seconds * 60)) + 1
    start = pose_math.apply(pose, np.array([[0.0, 0.0, params.rest_separation]]))
    scene = Scene("incline", (_body("incline", floor, plane=True),), _still(frames, 1, [pose]),
                  start.astype(np.float32), settle_frames=0)
    traj = simulate(scene, params)
    v = (traj[-1, 0] - traj[-2, 0]) * 60.0
    k = params.friction
    # Coulomb: deceleration mu g cos(a); a lone particle is film, so film_coulomb adds to it.
    mu = params.coulomb + (params.film_coulomb if params.film_neighbours > 0 else 0.0)
    drive = max(G * (math.sin(a) - mu * math.cos(a)), 0.0)

    def law(t: float) -> float:
        return drive * (t if k == 0 else (1 - math.exp(-k * t)) / k)

    # A frame's position difference is the mean velocity over that frame: compare it with the law
    # half a frame before the end.
    return {"substeps": params.substeps, "drag_per_s": k, "coulomb": params.coulomb,
            "speed": float(np.linalg.norm(v)), "law": law(seconds - 0.5 / 60.0)}


# ---------------------------------------------------------------------------------------------- dam break
def dam_break(params: PBFParams, a: float = 0.055, width: int = 10, t_max: float = 5.2) -> dict:
    """Collapse of a column ``a`` wide and ``2a`` high against the back wall of a long tank.

    The front is the position of the ``width``-th furthest particle (one row across the tank)
    plus half a spacing, measured from the back wall; ``Z = front / a`` at ``T = t sqrt(2 g / a)``.
    """
    s = params.spacing
    nx = int(round(a / s))
    a = nx * s  # the column is whole lattice layers: its extent is nx spacings
    tank = open_box((9 * a, width * s, 3 * a), 4 * s)
    rs = params.rest_separation
    pts = lattice([0, 0, 0], [a, width * s, 2 * a], s)
    pts = pts[(pts[:, 0] < nx * s - 1e-9) & (pts[:, 1] < width * s - 1e-9) & (pts[:, 2] < 2 * nx * s - 1e-9)] + rs
    t_scale = math.sqrt(2 * G / a)
    frames = int(math.ceil(t_max / t_scale * 60)) + 1
    scene = Scene("dam_break", (_body("tank", tank),), _still(frames, 1), pts.astype(np.float32), settle_frames=0)
    traj = simulate(scene, params.for_particle_count(len(pts)))
    x = np.sort(traj[:, :, 0], axis=1)[:, -width] + 0.5 * s
    T = np.arange(frames) / 60.0 * t_scale
    Z = x / a
    z_at = np.interp(MARTIN_MOYCE_T, T, Z)
    return {"a": a, "particles": len(pts), "T": T.tolist(), "Z": Z.tolist(),
            "experiment_T": MARTIN_MOYCE_T.tolist(), "experiment_Z": MARTIN_MOYCE_Z.tolist(),
            "ratio": (z_at / MARTIN_MOYCE_Z).tolist()}


# ---------------------------------------------------------------------------------------------- orifice
def orifice(params: PBFParams, hole: int = 6, tank: int = 24, depth: int = 14, window: tuple[float, float] = (0.15, 0.45)) -> dict:
    """A square tank (``tank`` spacings wide, filled ``depth`` spacings deep) draining through a square
    hole ``hole`` spacings wide in its one-spacing-thick bottom.

    Over ``window`` (s, after the release) the discharge ``Q`` is the particle volume leaving the
    tank per second, and the head ``H`` the liquid's mean height above the inner bottom; the jet
    speed is the mean downward speed of the particles one hole width below the outlet, compared
    with ``sqrt(2 g (H + that drop))``; ``Cv_core`` and ``Cv_outer`` split it into the jet's core (within a
    quarter hole width of its axis) and the rest, to tell losses at the rim from losses in the bulk.
    """
    s = params.spacing
    w = hole * s
    L = tank * s
    box = open_box((L, L, (depth + 6) * s), 2 * s, hole=w, bottom=s)
    floor = trimesh.creation.box([1.0, 1.0, 0.02])
    rs = params.rest_separation
    pts = lattice([0, 0, 0], [L, L, depth * s], s)
    pts = pts[np.all(pts[:, :2] < L - 1e-9, axis=1) & (pts[:, 2] < depth * s - 1e-9)] + rs
    below = 0.5  # the floor lies far below, so the jet falls freely through the window
    poses = _still(int(window[1] * 60) + 2, 2, [pose_math.make_pose([0, 0, 0]), pose_math.make_pose([0, 0, -below])])
    scene = Scene("orifice", (_body("tank", box), _body("floor", floor, plane=True)), poses, pts.astype(np.float32), settle_frames=0)
    run = params.for_particle_count(len(pts))
    traj = simulate(scene, run)
    t = np.arange(len(traj)) / 60.0
    inside = traj[:, :, 2] > 0.0
    volume = inside.sum(1) * s**3
    f0, f1 = int(round(window[0] * 60)), int(round(window[1] * 60))
    q = (volume[f0] - volume[f1]) / (t[f1] - t[f0])
    head = volume[f0:f1 + 1].mean() / (L * L)
    cd = q / (w * w * math.sqrt(2 * G * head))
    drop = s + w  # from the inner bottom to the measuring band, one hole width below the outlet
    vz = -(traj[f0 + 1:f1 + 1, :, 2] - traj[f0:f1, :, 2]) * 60.0
    zmid = 0.5 * (traj[f0 + 1:f1 + 1, :, 2] + traj[f0:f1, :, 2])
    band = np.abs(zmid + drop) < 0.5 * s
    v_jet = float(vz[band].mean()) if band.any() else float("nan")
    v_ideal = math.sqrt(2 * G * (head + drop))
    cv = v_jet / v_ideal
    # Where the jet is slow: its core (within a quarter hole width of its axis) against its outer part.
    xy = 0.5 * (traj[f0 + 1:f1 + 1, :, :2] + traj[f0:f1, :, :2])
    r = np.linalg.norm(xy - (xy[band].mean(0) if band.any() else 0.0), axis=-1)
    core = band & (r < 0.25 * w)
    outer = band & (r >= 0.25 * w)
    cv_core = float(vz[core].mean()) / v_ideal if core.any() else float("nan")
    cv_outer = float(vz[outer].mean()) / v_ideal if outer.any() else float("nan")
    return {"hole_spacings": hole, "particles": len(pts), "substeps": run.substeps, "head_m": head,
            "Q_m3_s": q, "Cd": cd, "jet_speed": v_jet, "Cv": cv, "Cv_core": cv_core, "Cv_outer": cv_outer}


# ---------------------------------------------------------------------------------------------- rest and starts
def _jitter(traj: np.ndarray, dt: float) -> np.ndarray:
    """``[T - 2]`` RMS particle acceleration per frame (m/s^2) from second differences of ``[T, N, 3]`` positions."""
    x = traj.astype(np.float64)
    acc = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt**2
    return np.sqrt(np.mean(np.sum(acc**2, -1), -1))


def lattice_neighbours(radius_spacings: float) -> int:
    """Sites of a cubic lattice within ``radius_spacings`` spacings of one site, itself not counted (32 at 2). Sites at
    exactly the radius count: the solver's search is strict, but a resting liquid, compressed by a percent, holds
    them just inside."""
    m = int(np.ceil(radius_spacings))
    g = np.arange(-m, m + 1)
    r2 = (np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) ** 2).sum(-1)
    return int(np.count_nonzero((r2 > 0) & (r2 <= radius_spacings**2 + 1e-9)))


def rest(params: PBFParams, particles: int = 1200, frames: int = 60) -> dict:
    """Liquid at hydrostatic rest in an open 9.2 cm box: bulk density and acceleration jitter, the jitter also split
    by where the particles sit at the first frame (RMS over frames and particles, m/s^2): ``jitter_walls`` within
    one spacing of the box's bottom or sides, ``jitter_surface`` within one spacing of the liquid's top, and
    ``jitter_bulk`` the rest; it tells noise made at the walls from noise made inside the liquid."""
    from fluidmanip.geometry.query import BodyMesh
    from fluidmanip.scenes.seeding import seed_liquid

    inner = 0.092
    box = open_box((inner, inner, 0.1), 0.004)
    body = BodyMesh.from_trimesh(box)
    poses = _still(frames + 1, 1)
    pts = seed_liquid([body], poses[0], 0, particles, params.spacing, params.rest_separation)
    scene = Scene("rest", (_body("box", box),), poses, pts, settle_frames=40)
    solver = PBFSolver(params)
    state = solver.init(scene)
    traj = [state.positions]
    dens = []
    # The bulk: particles with at least 7/8 of a lattice site's neighbours within the kernel (28 of 32 at 2 spacings).
    full = 0.875 * lattice_neighbours(params.kernel_radius)
    for t in range(1, frames + 1):
        state = solver.step(state, poses[t])
        traj.append(state.positions)
        d = solver.densities()
        dens.append(d[solver.counts.numpy() >= full])
    d = np.concatenate(dens)
    x = np.asarray(traj, np.float64)
    acc2 = np.sum(((x[2:] - 2 * x[1:-1] + x[:-2]) / scene.dt**2) ** 2, -1)  # [T - 2, N]
    s = params.spacing
    x0 = x[0]
    walls = (x0[:, 2] < s) | (np.min(np.stack([x0[:, 0], inner - x0[:, 0], x0[:, 1], inner - x0[:, 1]]), 0) < s)
    surface = ~walls & (x0[:, 2] > x0[:, 2].max() - s)
    bulk = ~walls & ~surface

    def rms(mask: np.ndarray) -> float:
        return float(np.sqrt(acc2[:, mask].mean())) if mask.any() else float("nan")

    return {"particles": particles, "density_mean": float(d.mean()) if d.size else float("nan"),
            "density_p99": float(np.percentile(d, 99)) if d.size else float("nan"),
            "jitter": float(np.sqrt(acc2.mean(1)).mean()), "jitter_walls": rms(walls), "jitter_surface": rms(surface),
            "jitter_bulk": rms(bulk)}


def episode_start(params: PBFParams, family: str = "rotation", episodes: tuple[int, ...] = (0, 1), frames: int = 60,
                  seed: int = 7) -> list[dict]:
    """A catalog episode's frame 0 held at its initial poses for ``frames`` frames: how far the liquid
    sinks (mm, mean height) and the jitter of the first 10 frames against that of the last 20."""
    from fluidmanip.scenes.families import generate_config
    from fluidmanip.scenes.scene_config import build_scene

    rows = []
    for episode in episodes:
        cfg = generate_config(family, seed, episode, params.spacing)
        scene = build_scene(cfg, params.spacing, params.rest_separation)
        scene = replace(scene, poses=np.repeat(scene.poses[:1], frames + 1, 0))
        traj = simulate(scene, params.for_particle_count(len(scene.particles)))
        j = _jitter(traj, scene.dt)
        rows.append({"family": family, "seed": seed, "episode": episode, "particles": len(scene.particles),
                     "drop_mm": float(1000 * (traj[0, :, 2].mean() - traj[-1, :, 2].mean())),
                     "jitter_first10": float(j[:10].mean()), "jitter_rest": float(j[-20:].mean()),
                     "jitter_ratio": float(j[:10].mean() / j[-20:].mean())})
    return rows


def floor_film(params: PBFParams, side: int = 10, seconds: float = 2.0) -> dict:
    """A cube of ``side^3`` particles released just above a floor: how it spreads.

    Returns the footprint radius (m, RMS distance from the centre) at 1 s and at the end, the
    share of particles in the one-particle layer (centre below 1 spacing) and the share of
    particle-frames in the last second accelerating less than 0.01 m/s^2.
    """
    s = params.spacing
    floor = trimesh.creation.box([2.0, 2.0, 0.02])
    pts = lattice([0, 0, 0], [(side - 1) * s, (side - 1) * s, (side - 1) * s], s) + [0, 0, params.rest_separation + s]
    frames = int(seconds * 60) + 1
    scene = Scene("floor_film", (_body("floor", floor, plane=True),), _still(frames, 1), pts.astype(np.float32), settle_frames=0)
    traj = simulate(scene, params.for_particle_count(len(pts)))
    c = traj[:, :, :2] - traj[:, :, :2].mean(1, keepdims=True)
    radius = np.sqrt(np.mean(np.sum(c**2, -1), -1))
    x = traj[-61:].astype(np.float64)
    acc = np.linalg.norm((x[2:] - 2 * x[1:-1] + x[:-2]) * 3600.0, axis=-1)
    return {"particles": len(pts), "radius_1s": float(radius[60]), "radius_end": float(radius[-1]),
            "monolayer": float((traj[-1, :, 2] < s).mean()), "frozen": float((acc < 0.01).mean())}
