"""The simulator contract shared by the ground truth, the learned simulator and the trivial predictors.

All offer ``init(scene) -> State`` and ``step(state, controls) -> State``; rollout, metrics,
visualisation and control are written once against it. Rolling out on recorded episodes
(:mod:`fluidmanip.rollout`) asks for :class:`EpisodeSimulator`, which also starts from recorded history.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from fluidmanip.scenes.scene import Scene


@dataclass(frozen=True, eq=False)
class State:
    """The world at one frame.

    Attributes:
        positions: ``[N, 3]`` float32 liquid particle positions, world frame, metres.
        velocities: ``[N, 3]`` float32 particle velocities (m/s).
        poses: ``[Q, 7]`` float64 object poses at this frame (see :mod:`fluidmanip.geometry.pose`).
        frame: frame index (0 is the first recorded frame).
        history: learned simulators only: ``[H + 1, N, 3]`` positions at frames t-H .. t (the last is
            ``positions``); arrays may be torch tensors there, so gradients can flow through a rollout.
        pose_history: learned simulators only: ``[H, Q, 7]`` poses at frames t-H+1 .. t.
    """

    positions: Any
    velocities: Any
    poses: Any
    frame: int = 0
    history: Any = None
    pose_history: Any = None


class Simulator(Protocol):
    """What every simulator offers: the ground truth, the learned simulator, the trivial predictors.

    For the same scene all start from the same frame 0: a scene with ``settle_frames > 0`` is settled
    by the one shared step (:func:`fluidmanip.groundtruth.settling.settle`), never by one simulator alone.
    """

    def init(self, scene: Scene) -> State:
        """Prepare for ``scene`` and return its frame-0 state."""

    def step(self, state: State, controls: np.ndarray) -> State:
        """Advance one frame; ``controls`` are the objects' poses ``[Q, 7]`` at the next frame."""


def _numpy(x) -> np.ndarray:
    """A state's array as numpy (torch tensors are detached and brought to the CPU)."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def simulate_frames(sim: Simulator, scene: Scene, frames: int | None = None, progress: bool = False) -> np.ndarray:
    """Positions ``[T, N, 3]`` float32 of ``scene`` under ``sim``: ``init(scene)``, then ``step`` with each next
    frame's poses as controls; ``T`` is ``frames`` (at most the scene's) or all of the scene's frames."""
    frames = scene.frames if frames is None else min(int(frames), scene.frames)
    state = sim.init(scene)
    out = np.empty((frames, len(scene.particles), 3), dtype=np.float32)
    out[0] = _numpy(state.positions)
    steps = range(1, frames)
    if progress:
        from tqdm import tqdm

        steps = tqdm(steps, desc=scene.name, unit="frame", leave=False)
    for t in steps:
        state = sim.step(state, scene.poses[t])
        out[t] = _numpy(state.positions)
    return out


class EpisodeSimulator(Simulator, Protocol):
    """A simulator that continues a recorded episode: the learned models and the trivial predictors.

    ``device`` and ``dtype`` are the torch device and dtype of its tensors; ``State.positions`` are torch tensors.
    """

    device: Any
    dtype: Any

    def set_meshes(self, meshes: list, kinematic: list, planes: list | None = None) -> None:
        """Use these objects from now on: ``(vertices [V, 3], faces [F, 3])`` per object, body frame."""

    def init_from(self, positions: Any, poses: Any, frame: int = 0) -> State:
        """The state at ``frame`` from recorded history: positions ``[H + 1, N, 3]`` (frames t-H .. t) and
        poses ``[H, Q, 7]`` (frames t-H+1 .. t)."""
