"""An episode frame by frame as the exporters write it: particles with velocities, objects posed.

Every per-frame exporter (VTK, PLY) writes, for each exported frame ``t``:

- the particles: positions ``[N, 3]`` float32 (m, world frame) and finite-difference velocities
  ``[N, 3]`` (m/s; backward difference, forward at frame 0);
- the objects: every object's body-frame mesh placed by its pose at ``t`` and concatenated into one
  triangle mesh, vertices ``[V, 3]`` float64 (m, world frame), faces ``[F, 3]`` int64 and the object
  index of each face ``[F]`` (the object's position in ``object_names``);
- once per episode, ``episode.json``: the time step, spacing, frames written and the objects.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fluidmanip.data.trajectories import EpisodeView, FrameReader
from fluidmanip.errors import FluidmanipError
from fluidmanip.geometry.pose import apply


def frame_indices(frames: int, stride: int = 1, limit: int | None = None) -> list[int]:
    """Frames ``0, stride, 2 stride, ...`` below ``min(frames, limit)``."""
    if stride < 1:
        raise FluidmanipError(f"--stride must be at least 1, got {stride}")
    if limit is not None and limit < 1:
        raise FluidmanipError(f"--frames must be at least 1, got {limit}")
    return list(range(0, min(frames, limit or frames), stride))


@dataclass(frozen=True)
class PosedObjects:
    vertices: np.ndarray  # [V, 3] world frame, m
    faces: np.ndarray  # [F, 3] indices into vertices
    object_index: np.ndarray  # [F] the object each face belongs to


def posed_objects(ep: EpisodeView, t: int) -> PosedObjects:
    """All of ``ep``'s object meshes at frame ``t``, in the world frame, as one mesh."""
    verts, faces, owner, base = [], [], [], 0
    for k in range(len(ep.objects)):
        v, f = ep.mesh_of(k)
        verts.append(apply(ep.poses[t, k], np.asarray(v, np.float64)))
        faces.append(np.asarray(f, np.int64) + base)
        owner.append(np.full(len(f), k, np.int32))
        base += len(v)
    if not verts:
        return PosedObjects(np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int32))
    return PosedObjects(np.concatenate(verts), np.concatenate(faces), np.concatenate(owner))


def particle_frame(reader: FrameReader, t: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(positions [N, 3] float32, velocities [N, 3] float32)`` at frame ``t``."""
    return reader[t], reader.velocity(t, dt).astype(np.float32)


def write_episode_json(out: Path, ep: EpisodeView, frames: list[int], dt: float, spacing: float) -> Path:
    """``out/episode.json``: what the per-frame files do not say (time step, spacing, object names)."""
    info = {
        "episode": ep.name,
        "dt": dt,
        "spacing": spacing,
        "frames": [int(t) for t in frames],
        "particles": ep.particles,
        "objects": [{"index": k, "name": o.name, "mesh": o.mesh, "kinematic": o.kinematic, "plane": o.plane}
                    for k, o in enumerate(ep.objects)],
        "units": "SI: metres, seconds; world frame z-up",
    }
    path = out / "episode.json"
    path.write_text(json.dumps(info, indent=1))
    return path
