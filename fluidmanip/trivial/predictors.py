"""Trivial predictors: what a learned simulator must beat, behind the simulator contract.

Nothing here is learned. Each predictor offers ``init(scene) -> State`` and ``step(state, controls) -> State``
(:class:`fluidmanip.state.Simulator`; ``controls`` are the objects' poses ``[Q, 7]`` at the next frame) and
the episode interface of :mod:`fluidmanip.rollout` (``set_meshes``, ``init_from``), so
:func:`fluidmanip.rollout.rollout_file` writes their rollouts in the learned models' file format, from the
same copied frames 0..H and with the same recorded controls. "The start" below is the state a
predictor is initialised with: frame 0 of a scene, or the last copied frame of a recorded episode.

* :class:`Static`: every particle stays where it is at the start.
* :class:`Carried`: a particle inside the convex hull of a kinematic object at the start (its cavity, for a
  jug or a closed drum) moves rigidly with that object (the first such object in scene order); the others stay.
* :class:`Ballistic`: free fall, with the integrator every learned model uses
  (:func:`fluidmanip.integrator.next_position`, a = g dt^2 per frame^2) and the start velocity of the history;
  a floor plane stops a particle ``clearance`` above it (inelastic: it stays there); every other object is ignored.

Shapes: positions ``[N, 3]`` float32 torch tensors (CPU), world frame, metres; ``State.velocities`` in m/s;
``State.history`` the last two positions ``[2, N, 3]`` (what the next step needs); poses ``[Q, 7]`` float64.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import ConvexHull, QhullError

from fluidmanip.geometry import pose as pose_math
from fluidmanip.groundtruth.settling import settle
from fluidmanip.integrator import next_position
from fluidmanip.scenes.scene import Scene
from fluidmanip.state import State

# A particle on a hull face counts as inside: the ground truth keeps liquid r_s (millimetres) from walls,
# so this only absorbs rounding of the body-frame transform (metres, float64).
_HULL_TOLERANCE = 1e-9


class TrivialPredictor:
    """Common part: the objects, the start, and the state bookkeeping; subclasses define :meth:`advance`.

    Args:
        dt: seconds per frame (velocities in the returned states are displacements / ``dt``).
    """

    name = ""
    description = ""

    def __init__(self, dt: float = 1.0 / 60.0):
        self.dt = float(dt)
        self.device = torch.device("cpu")
        self.dtype = torch.float32
        self.vertices: list[np.ndarray] = []
        self.kinematic: list[bool] = []
        self.planes: list[bool] = []

    def set_meshes(self, meshes: list, kinematic: list, planes: list | None = None) -> None:
        """Use these objects from now on: ``(vertices [V, 3], faces [F, 3])`` per object, body frame."""
        self.vertices = [np.asarray(v, np.float64) for v, _ in meshes]
        self.kinematic = [bool(k) for k in kinematic]
        self.planes = [bool(p) for p in planes] if planes is not None else [False] * len(meshes)

    def init(self, scene: Scene) -> State:
        """Frame 0 of ``scene`` (settled by the shared step when it needs it): its particles at rest, its frame-0 poses."""
        scene = settle(scene)
        self.set_meshes([(o.vertices, o.faces) for o in scene.objects], [o.kinematic for o in scene.objects],
                        [o.plane for o in scene.objects])
        x = torch.as_tensor(np.asarray(scene.particles), dtype=self.dtype)
        return self.init_from(torch.stack([x, x]), np.asarray(scene.poses[:1]), 0)

    def init_from(self, positions, poses, frame: int = 0) -> State:
        """The state at ``frame`` from recorded history: positions ``[K, N, 3]`` (K >= 2, the last is the start)
        and poses ``[K', Q, 7]`` (the last at the start frame)."""
        history = torch.as_tensor(positions, dtype=self.dtype)[-2:].cpu()
        if history.ndim != 3 or len(history) < 2:
            raise ValueError(f"positions must be [K >= 2, N, 3], got {tuple(history.shape)}")
        pose = np.asarray(torch.as_tensor(poses).detach().cpu(), dtype=np.float64)[-1]
        self.start(history[-1], pose)
        return State(history[-1], (history[-1] - history[-2]) / self.dt, pose, frame, history, pose[None])

    def step(self, state: State, controls) -> State:
        """Advance one frame; ``controls`` are the objects' poses ``[Q, 7]`` at the next frame."""
        controls = np.asarray(torch.as_tensor(controls).detach().cpu(), dtype=np.float64)
        if controls.shape != np.shape(state.poses):
            raise ValueError(f"controls must have shape {tuple(np.shape(state.poses))}, got {controls.shape}")
        x_next, x_prev = self.advance(state.history[-2], state.history[-1], controls)
        history = torch.stack([x_prev, x_next])
        return State(x_next, (x_next - x_prev) / self.dt, controls, state.frame + 1, history, controls[None])

    def start(self, x: torch.Tensor, pose: np.ndarray) -> None:
        """Prepare from the start positions ``[N, 3]`` and poses ``[Q, 7]`` (nothing to prepare by default)."""

    def advance(self, x_prev: torch.Tensor, x: torch.Tensor, controls: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """``(x[t+1], x[t]')``: the next positions ``[N, 3]``, and the current ones as the next step should see
        them (a particle stopped this step gets ``x[t]' = x[t+1]``: zero velocity)."""
        raise NotImplementedError


class Static(TrivialPredictor):
    name = "static"
    description = "the liquid stays where it is at the start"

    def advance(self, x_prev, x, controls):
        return x.clone(), x


def _hull(vertices: np.ndarray) -> np.ndarray | None:
    """Half-space equations ``[F, 4]`` of the convex hull of body-frame vertices (None for a degenerate mesh)."""
    try:
        return ConvexHull(vertices).equations
    except (QhullError, ValueError):  # flat or too few vertices: such an object holds no liquid
        return None


class Carried(TrivialPredictor):
    name = "carried"
    description = "liquid inside a kinematic object's convex hull at the start moves rigidly with it, the rest stays"

    def set_meshes(self, meshes, kinematic, planes=None):
        super().set_meshes(meshes, kinematic, planes)
        self.hulls = [_hull(v) if k and not p else None for v, k, p in zip(self.vertices, self.kinematic, self.planes)]
        self.owner = np.zeros(0, dtype=np.int64)
        self.local = np.zeros((0, 3))

    def containers(self, x: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """Per particle ``[N]``: the index of the first kinematic object whose hull contains it, or -1."""
        owner = np.full(len(x), -1, dtype=np.int64)
        for k, eq in enumerate(self.hulls):
            if eq is None:
                continue
            local = pose_math.apply_inverse(pose[k], x)
            inside = np.all(local @ eq[:, :3].T + eq[:, 3] <= _HULL_TOLERANCE, axis=1)
            owner[(owner < 0) & inside] = k
        return owner

    def start(self, x, pose):
        x = x.numpy().astype(np.float64)
        self.owner = self.containers(x, pose)
        self.local = np.zeros_like(x)
        for k in np.unique(self.owner[self.owner >= 0]):
            self.local[self.owner == k] = pose_math.apply_inverse(pose[k], x[self.owner == k])

    def advance(self, x_prev, x, controls):
        out = x.numpy().copy()
        for k in np.unique(self.owner[self.owner >= 0]):
            sel = self.owner == k
            out[sel] = pose_math.apply(controls[k], self.local[sel])
        return torch.as_tensor(out, dtype=self.dtype), x


class Ballistic(TrivialPredictor):
    """Args: ``gravity`` (m/s^2, world, ``[3]``), ``clearance`` (m above a floor plane where particles stop)."""

    name = "ballistic"
    description = "free fall from the start velocity, stopped on floor planes, containers ignored"

    def __init__(self, dt: float = 1.0 / 60.0, gravity=(0.0, 0.0, -9.81), clearance: float = 0.003):
        super().__init__(dt)
        self.step_gravity = torch.as_tensor(np.asarray(gravity, np.float64) * self.dt**2, dtype=self.dtype)
        self.clearance = float(clearance)

    def advance(self, x_prev, x, controls):
        x_next = next_position(x, x_prev, self.step_gravity)
        stopped = torch.zeros(len(x), dtype=torch.bool)
        for k, plane in enumerate(self.planes):
            if not plane:
                continue
            local = pose_math.apply_inverse(controls[k], x_next.numpy().astype(np.float64))
            below = local[:, 2] < self.clearance
            if below.any():
                local[below, 2] = self.clearance
                x_next = torch.where(torch.as_tensor(below)[:, None], torch.as_tensor(pose_math.apply(controls[k], local), dtype=self.dtype),
                                     x_next)
                stopped |= torch.as_tensor(below)
        return x_next, torch.where(stopped[:, None], x_next, x)


PREDICTORS: dict[str, type[TrivialPredictor]] = {cls.name: cls for cls in (Static, Carried, Ballistic)}
