"""Scenes as data: YAML / dataclass scene configs and their conversion to a :class:`Scene`.

Example (``my_scene.yaml``)::

    name: my_pour
    frames: 200
    objects:
      - {name: floor, mesh: floor, plane: true}
      - {name: cup, mesh: martini, position: [0.12, 0.0, 0.0]}
      - name: jug
        mesh: vase
        kinematic: true
        position: [0.0, 0.0, 0.16]
        motion: {type: tilt, axis: [0, 1, 0], angle: 2.0, speed: 1.2, pivot: [0.045, 0, 0.12]}
    liquid:
      - {container: jug, particles: 1000}
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fluidmanip.typed_config import from_dict, load_yaml
from fluidmanip.errors import ConfigError
from fluidmanip.geometry import pose
from fluidmanip.geometry.query import BodyMesh
from fluidmanip.scenes.seeding import seed_liquid
from fluidmanip.scenes.motions import make_motion
from fluidmanip.scenes.scene import ObjectType, Scene, SceneObject

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class ObjectConfig:
    """One rigid body of a scene."""

    name: str  # unique object name within the scene
    mesh: str  # mesh catalog name (`fluidmanip meshes` lists them) or a path to an OBJ/STL/PLY file in metres
    kinematic: bool = False  # true: moved by `motion`; false: stationary for the whole episode
    position: Vec3 = (0.0, 0.0, 0.0)  # initial world position of the body origin (m)
    rotation: Vec3 = (0.0, 0.0, 0.0)  # initial world orientation as a rotation vector (rad)
    motion: dict | None = None  # {type: NAME, ...params} of fluidmanip.scenes.motions; None keeps the body still
    plane: bool = False  # ground truth collides with the half-space z_b <= 0 instead of the mesh (infinite floor)
    scale: float = 1.0  # uniform scale applied to a file mesh
    thin_shell: float | None = None  # opt-in for open file meshes: thicken into a solid of this wall thickness (m)


@dataclass(frozen=True)
class FillConfig:
    """One body of liquid at the start of an episode."""

    container: str | None = None  # object whose cavity is filled from the bottom; None fills `box`
    particles: int = 1000  # number of particles
    box: tuple[Vec3, Vec3] | None = None  # world-frame box (min corner, max corner) to fill instead (m)


@dataclass(frozen=True)
class SceneConfig:
    """A whole scene; generators produce these, users may write them as YAML."""

    name: str  # scene name, stored in data files
    objects: tuple[ObjectConfig, ...]  # rigid bodies
    liquid: tuple[FillConfig, ...]  # initial liquid, filled in order
    frames: int = 415  # recorded frames, frame 0 included
    dt: float = 1.0 / 60.0  # seconds per frame
    settle_frames: int = 40  # damped frames at the initial poses before frame 0, then undamped until the kinetic energy stops falling
    viscosity: float | None = None  # XSPH viscosity c of this scene's liquid; None keeps the solver's (0.01)
    wall_friction: float | None = None  # wall drag rate k (1/s): tangential velocity relative to a wall decays as exp(-k t) in contact; .inf is no-slip; None keeps the solver's (0.5)
    info: dict = field(default_factory=dict)  # free-form facts (generator family, seed, motion draws)


def resolve_mesh(ref: str, scale: float = 1.0, thin_shell: float | None = None):
    """A ``trimesh.Trimesh`` for a catalog name or a mesh file path."""
    from fluidmanip.geometry.mesh_catalog import CATALOG, get_mesh

    if ref in CATALOG:
        mesh = get_mesh(ref)
        if scale != 1.0:
            mesh.apply_scale(scale)
        return mesh
    path = Path(ref)
    if not path.suffix:
        raise ConfigError(f"mesh {ref!r} is neither a catalog name ({', '.join(sorted(CATALOG))}) nor a mesh file path")
    from fluidmanip.geometry.loading import load_mesh

    return load_mesh(path, scale=scale, thin_shell_thickness=thin_shell)


def initial_pose(obj: ObjectConfig) -> np.ndarray:
    return pose.make_pose(obj.position, pose.quat_from_rotvec(np.asarray(obj.rotation, dtype=np.float64)))


def build_scene(cfg: SceneConfig, spacing: float, clearance: float) -> Scene:
    """Meshes, pose trajectories and the seeded liquid of ``cfg``.

    Args:
        spacing: liquid lattice spacing (m).
        clearance: distance kept between seeded particles and surfaces (m), the solver's ``r_s``.
    """
    if not cfg.objects:
        raise ConfigError(f"scene {cfg.name!r} has no objects")
    names = [o.name for o in cfg.objects]
    if len(set(names)) != len(names):
        raise ConfigError(f"scene {cfg.name!r}: object names must be unique, got {names}")
    objects, trajectories = [], []
    for o in cfg.objects:
        mesh = resolve_mesh(o.mesh, o.scale, o.thin_shell)
        kind = ObjectType.KINEMATIC if o.kinematic else ObjectType.STATIONARY
        objects.append(SceneObject(o.name, o.mesh, np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.int32), kind, o.plane))
        pose0 = initial_pose(o)
        if o.motion is not None and not o.kinematic:
            raise ConfigError(f"object {o.name!r} has a motion but is not kinematic; set kinematic: true")
        spec = o.motion or {"type": "static"}
        trajectories.append(make_motion(spec, pose0, cfg.frames, cfg.dt))
    poses = np.stack(trajectories, axis=1)
    bodies = [None if ob.plane else BodyMesh(ob.vertices, ob.faces) for ob in objects]
    particles = np.zeros((0, 3))
    for fill in cfg.liquid:
        if fill.container is not None and fill.container not in names:
            raise ConfigError(f"liquid container {fill.container!r} is not an object of scene {cfg.name!r}")
        idx = None if fill.container is None else names.index(fill.container)
        pts = seed_liquid(bodies, poses[0], idx, fill.particles, spacing, clearance, fill.box, taken=particles)
        particles = np.concatenate([particles, pts], 0)
    if len(particles) == 0:
        raise ConfigError(f"scene {cfg.name!r} has no liquid; add a `liquid` entry")
    return Scene(cfg.name, tuple(objects), poses, particles.astype(np.float32), cfg.dt, cfg.settle_frames, dict(cfg.info))


def scene_config_from_dict(data: dict) -> SceneConfig:
    return from_dict(SceneConfig, data)


def load_scene_config(path: str | Path) -> SceneConfig:
    return load_yaml(SceneConfig, path)


def solo_configs(cfg: SceneConfig) -> list[SceneConfig]:
    """One scene per liquid fill, all objects kept: each source's liquid simulated alone (the paper's Figure 1(b))."""
    from dataclasses import replace

    return [replace(cfg, name=f"{cfg.name}_{fill.container or 'box'}_alone", liquid=(fill,)) for fill in cfg.liquid]
