"""The runtime description of one episode: objects, their poses over time, the liquid.

A :class:`Scene` is what both simulators consume (``init(scene) -> State``); the poses of
every object for every frame are its controls. Scenes are produced by the generators in
:mod:`fluidmanip.scenes.families` from data (YAML / dataclass configs).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np


class ObjectType(str, Enum):
    """Rigid-body type; its one-hot encoding is a model input."""

    KINEMATIC = "kinematic"  # moved by its controls
    STATIONARY = "stationary"  # pose fixed for the whole episode


@dataclass(frozen=True, eq=False)
class SceneObject:
    """A rigid body.

    Attributes:
        name: unique within the scene (``"jug"``, ``"cup"``, ``"floor"``).
        mesh: the mesh reference: a catalog name or a file path.
        vertices: ``[V, 3]`` float, body frame, metres.
        faces: ``[F, 3]`` int, outward winding.
        type: kinematic or stationary.
        plane: the ground truth treats the body as the half-space ``z_b <= 0`` (an infinite floor)
            instead of colliding with the mesh; learned models still see the mesh.
    """

    name: str
    mesh: str
    vertices: np.ndarray
    faces: np.ndarray
    type: ObjectType
    plane: bool = False

    @property
    def kinematic(self) -> bool:
        return self.type is ObjectType.KINEMATIC


@dataclass(frozen=True, eq=False)
class Scene:
    """One episode's set-up.

    Attributes:
        name: scene family (``"rotation"``, ``"stirring"``, ...).
        objects: the ``Q`` rigid bodies.
        poses: ``[T, Q, 7]`` world poses per frame (``T`` frames including frame 0).
        particles: ``[N, 3]`` world positions of the liquid at frame 0, or before settling when
            ``settle_frames > 0``.
        dt: seconds per frame.
        settle_frames: damped frames simulated at the frame-0 poses before frame 0 is recorded (the ground
            truth then runs undamped until the kinetic energy stops falling; 0 starts as given).
            :func:`fluidmanip.groundtruth.settling.settle` does it once for every simulator.
        info: free-form facts about the episode (seed, motion parameters), stored in files.
        velocities: ``[N, 3]`` particle velocities at frame 0 (m/s, world frame); None: at rest.
    """

    name: str
    objects: tuple[SceneObject, ...]
    poses: np.ndarray
    particles: np.ndarray
    dt: float = 1.0 / 60.0
    settle_frames: int = 40
    info: dict = field(default_factory=dict)
    velocities: np.ndarray | None = None

    def __post_init__(self):
        q = len(self.objects)
        if self.velocities is not None and np.shape(self.velocities) != np.shape(self.particles):
            raise ValueError(f"velocities must have the particles' shape {np.shape(self.particles)}, "
                             f"got {np.shape(self.velocities)}")
        if self.poses.ndim != 3 or self.poses.shape[1:] != (q, 7):
            raise ValueError(f"poses must be [T, {q}, 7], got {self.poses.shape}")
        names = [o.name for o in self.objects]
        if len(set(names)) != len(names):
            raise ValueError(f"object names must be unique, got {names}")
        for k, o in enumerate(self.objects):
            if not o.kinematic and not np.allclose(self.poses[:, k], self.poses[0, k]):
                raise ValueError(f"stationary object {o.name!r} moves")

    @property
    def frames(self) -> int:
        return self.poses.shape[0]

    def index(self, name: str) -> int:
        """Index of the object called ``name``."""
        for k, o in enumerate(self.objects):
            if o.name == name:
                return k
        raise KeyError(name)
