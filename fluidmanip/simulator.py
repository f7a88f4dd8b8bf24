"""The learned simulator: graph building + network + integrator behind the simulator contract.

``X[t+1] = s_theta(X[t], U[t])``: :meth:`LearnedSimulator.step` takes the objects' poses at the next
frame as controls, builds the graph from the last ``H + 1`` positions and ``H + 1`` poses, asks the
network for a normalized acceleration, de-normalizes it and integrates (semi-implicit Euler).
Tensors stay on the model's device; a rollout is differentiable end to end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from fluidmanip.graph.build import HISTORY, SceneMeshes, build_graph
from fluidmanip.groundtruth.settling import settle
from fluidmanip.integrator import next_position
from fluidmanip.scenes.scene import Scene
from fluidmanip.state import State


@dataclass(frozen=True)
class GraphSettings:
    """How a model's graphs are built (saved in checkpoints)."""

    r_liquid: float  # liquid-liquid radius (m)
    r_object: float  # liquid-object radius (m)
    mesh_nodes: bool = True  # mesh nodes and object-mesh edges (Full) or not (Ablated)
    surface_velocity: bool = False  # surface-point velocity in liquid-object edges
    kind: str = "ours"  # "ours" (fluidmanip.graph.build) or "baseline" (fluidmanip.graph.baseline)
    mesh_edges: bool = False  # baselines: mesh-connectivity edges (MGN*)
    oversample: float = 1.0  # baselines: vertex-count factor of the oversampled object meshes
    crossing_offset: float = 0.0  # > 0: after each step, undo surface crossings, placing particles this far (m) in front
    invariant: bool = False  # Galilean-invariant liquid features (accelerations, relative velocities; graph.build)
    contact_growth: bool = False  # liquid-object radius grows with a particle's last displacement
    gravity: tuple[float, float, float] | None = None  # gravity per frame^2 (m): given, not learned: the network predicts the rest
    density_rest: float | None = None  # kernel density of the liquid at rest: adds the compression rho / rho_rest - 1 as a liquid feature
    crossing_slip: bool = True  # the projection undoes only the normal part of a crossing (False: stop at the crossing point)
    signed_walls: bool = False  # liquid-object edges carry the signed distance to the surface (negative inside the solid)
    floor_catch: bool = False  # a particle below a floor's top face keeps an edge to the floor whatever its depth
    acceleration_lags: int | None = None  # invariant: the newest accelerations kept as liquid features (None: all H - 1)
    head_radius: float | None = None  # with gravity: the liquid above each particle, columns of this radius (m), as a liquid feature
    head_norm: float = 1.0  # the column weight of one lattice layer (head in layers)
    support_memory: bool = False  # invariant, with gravity: the last a - g split into pair and wall pushes, walls turned with the walls (graph.memory)
    memory_clip: float = 0.0  # support_memory: the longest last a - g it reads (m / frame^2; 0: no limit)
    memory_lags: int = 1  # support_memory: the mean of the newest this many a - g is split
    memory_smooth: bool = False  # support_memory: pairs weighted by a kernel of their distance at t-1 and t, so the memory is continuous as pairs enter and leave (graph.memory.pair_weight)
    wall_entry: bool = False  # a particle past the middle of a thin wall meets it at the face it entered through (graph.build.entry_points)


def make_graph(settings: GraphSettings, positions: torch.Tensor, poses: torch.Tensor, meshes: SceneMeshes):
    if settings.kind == "baseline":
        from fluidmanip.graph.baseline import build_baseline_graph

        return build_baseline_graph(positions, poses, meshes, settings.r_liquid, settings.r_object, settings.mesh_edges)
    return build_graph(positions, poses, meshes, settings.r_liquid, settings.r_object, settings.mesh_nodes,
                       settings.surface_velocity, settings.invariant, settings.contact_growth, gravity_tensor(settings, positions),
                       settings.density_rest, settings.signed_walls, settings.floor_catch, settings.acceleration_lags,
                       settings.head_radius, settings.head_norm, settings.support_memory, settings.memory_clip,
                       settings.memory_lags, settings.memory_smooth, settings.wall_entry)


def gravity_tensor(settings: GraphSettings, like: torch.Tensor) -> torch.Tensor | None:
    """The given gravity ``[3]`` (m / frame^2) on ``like``'s device and dtype, or None when it is learned."""
    if settings.gravity is None:
        return None
    return torch.as_tensor(settings.gravity, dtype=like.dtype, device=like.device)


def prepare_meshes(settings: GraphSettings, meshes: SceneMeshes) -> SceneMeshes:
    """The scene's objects as the model sees them (oversampled for the baselines)."""
    if settings.oversample > 1.0:
        from fluidmanip.graph.baseline import oversampled_meshes

        return oversampled_meshes(meshes, settings.oversample)
    return meshes


def advance(model: torch.nn.Module, settings: GraphSettings, meshes: SceneMeshes, history: torch.Tensor,
            pose_history: torch.Tensor, controls: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """One learned step on tensors: ``history`` ``[H + 1, N, 3]`` and ``pose_history`` ``[H, Q, 7]`` shifted by one
    frame, with ``controls`` ``[Q, 7]`` (the poses at the new frame) appended. Differentiable."""
    poses = torch.cat([pose_history, controls[None]], 0)
    a = model.target.inverse(model(make_graph(settings, history, poses, meshes)))
    g = gravity_tensor(settings, history)
    if g is not None:
        a = a + g
    x_next = next_position(history[-1], history[-2], a)
    if settings.crossing_offset > 0:
        from fluidmanip.projection import project_crossings

        x_next, _ = project_crossings(history[-1], x_next, pose_history[-1], controls, meshes, settings.crossing_offset,
                                      settings.crossing_slip)
    return torch.cat([history[1:], x_next[None]], 0), torch.cat([pose_history[1:], controls[None]], 0)


class LearnedSimulator:
    """``init(scene) -> State`` and ``step(state, controls) -> State`` around a trained network.

    Args:
        model: a network from :mod:`fluidmanip.models` (its ``target`` normalizer de-normalizes outputs).
        settings: graph settings the model was trained with.
        device: torch device of the model.
    """

    def __init__(self, model: torch.nn.Module, settings: GraphSettings, device: str | torch.device = "cpu"):
        self.model = model
        self.settings = settings
        self.device = torch.device(device)
        # Tensors follow the model's precision (float64 models give exact gradient checks).
        self.dtype = next(model.parameters(), torch.zeros(())).dtype if hasattr(model, "parameters") else torch.float32
        self.meshes: SceneMeshes | None = None

    @classmethod
    def from_checkpoint(cls, path, device: str | torch.device = "cpu", **overrides) -> "LearnedSimulator":
        """The simulator of a checkpoint written by ``fluidmanip train``; ``overrides`` replace graph settings
        (``crossing_offset=0.0`` gives the raw network without the crossing projection)."""
        from fluidmanip.checkpoint import simulator_from_checkpoint  # checkpoint builds on this module

        return simulator_from_checkpoint(path, device, **overrides)[0]

    def set_meshes(self, meshes: list[tuple[np.ndarray, np.ndarray]], kinematic, planes=None) -> None:
        """Use these objects (``(vertices, faces)`` per object, body frame) from now on."""
        self.meshes = prepare_meshes(self.settings, SceneMeshes.from_arrays(meshes, kinematic, device=self.device, planes=planes,
                                                                            dtype=self.dtype))

    def init(self, scene: Scene) -> State:
        """Frame 0 of ``scene``, the same as the ground truth's: a scene that still needs settling is settled by
        the shared step (:func:`fluidmanip.groundtruth.settling.settle`, default solver settings). The history
        before it moves at the frame-0 velocities (at rest when the scene has none)."""
        scene = settle(scene)
        self.set_meshes([(o.vertices, o.faces) for o in scene.objects], [o.kinematic for o in scene.objects],
                        [o.plane for o in scene.objects])
        x = torch.as_tensor(np.asarray(scene.particles), dtype=self.dtype, device=self.device)
        u = torch.as_tensor(np.asarray(scene.poses[0]), dtype=self.dtype, device=self.device)
        if scene.velocities is None:
            hist = x.expand(HISTORY + 1, *x.shape)
        else:
            step = torch.as_tensor(np.asarray(scene.velocities), dtype=self.dtype, device=self.device) * scene.dt
            back = torch.arange(HISTORY, -1, -1, dtype=self.dtype, device=self.device)  # frames before 0, oldest first
            hist = x[None] - back[:, None, None] * step[None]
        return self.init_from(hist, u.expand(HISTORY, *u.shape))

    def init_from(self, positions: torch.Tensor, poses: torch.Tensor, frame: int = 0) -> State:
        """A state from known history: positions ``[H + 1, N, 3]`` (frames t-H .. t), poses ``[H, Q, 7]`` (t-H+1 .. t)."""
        positions = torch.as_tensor(positions, dtype=self.dtype, device=self.device)
        poses = torch.as_tensor(poses, dtype=self.dtype, device=self.device)
        return State(positions[-1], positions[-1] - positions[-2], poses[-1], frame, positions, poses)

    def step(self, state: State, controls) -> State:
        """Advance one frame; ``controls`` are the objects' poses ``[Q, 7]`` at the next frame."""
        controls = torch.as_tensor(controls, dtype=self.dtype, device=self.device)
        if controls.shape != state.pose_history.shape[1:]:
            raise ValueError(f"controls must have shape {tuple(state.pose_history.shape[1:])}, got {tuple(controls.shape)}")
        history, poses = advance(self.model, self.settings, self.meshes, state.history, state.pose_history, controls)
        return State(history[-1], history[-1] - history[-2], controls, state.frame + 1, history, poses)
