"""Small synthetic episode and rollout files for the viewer, export and import tests (no simulation).

A floor (plane) slab, a stationary box and a kinematic paddle that slides along +x; a lattice block
of liquid that drifts along +x and spreads, so frames differ visibly and speeds vary by particle.
"""

from pathlib import Path

import h5py
import numpy as np
import trimesh

from fluidmanip.data import episodes as episode_format
from fluidmanip.data.trajectories import ROLLOUT_FORMAT

DT = 1.0 / 60.0
SPACING = 0.01


def _box(extents, centre):
    m = trimesh.creation.box(extents)
    m.apply_translation(centre)
    return np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.int32)


def scene_meshes() -> dict:
    return {
        "slab": _box([0.5, 0.5, 0.02], [0, 0, -0.01]),
        "box": _box([0.06, 0.06, 0.06], [0, 0, 0.03]),
        "paddle": _box([0.01, 0.08, 0.08], [0, 0, 0.04]),
    }


OBJECTS = [episode_format.ObjectInfo("floor", "slab", False, True), episode_format.ObjectInfo("box", "box", False, False),
           episode_format.ObjectInfo("paddle", "paddle", True, False)]


def trajectory(frames: int, side: int, seed: int, drift: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """``(positions [T, side^3, 3] float32, poses [T, 3, 7])``: the block drifts at ``drift`` m/s along +x."""
    rng = np.random.default_rng(seed)
    g = np.arange(side) * SPACING
    block = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) + [-0.15, -0.05, 0.02]
    spread = rng.normal(0.0, 0.05, block.shape)  # m/s, a different velocity per particle
    t = np.arange(frames)[:, None, None] * DT
    positions = block[None] + t * (np.array([drift, 0.0, 0.0]) + spread)
    poses = np.zeros((frames, 3, 7))
    poses[..., 6] = 1.0
    poses[:, 1, :3] = [0.15, 0.1, 0.0]
    poses[:, 2, 0] = -0.2 + drift * t[:, 0, 0]
    return positions.astype(np.float32), poses


def write_episodes(path: Path, episodes: int = 2, frames: int = 20, side: int = 7) -> Path:
    meta = {"scene": "synthetic", "dt": DT, "spacing": SPACING, "gravity": np.array([0.0, 0.0, -9.81]),
            "solver": {}, "generator": {"kind": "test"}}
    with h5py.File(path, "w") as f:
        episode_format.write_root(f, meta)
        for i in range(episodes):
            pos, poses = trajectory(frames, side, seed=i)
            episode_format.write_episode(f, i, pos, poses, OBJECTS, scene_meshes(), {"seed": i})
    return path


def write_rollout(path: Path, episodes: int = 2, frames: int = 20, side: int = 7, drift: float = 0.03) -> Path:
    """A rollout file whose predictions lag the truth by up to ``drift`` metres (growing with time)."""
    write_episodes(path, episodes, frames, side)
    with h5py.File(path, "a") as f:
        f.attrs["format"] = ROLLOUT_FORMAT
        for name, g in f["episodes"].items():
            true = g["positions"][()]
            lag = np.linspace(0.0, drift, frames, dtype=np.float32)[:, None, None] * np.array([-1.0, 0.0, 0.5], np.float32)
            g.create_dataset("predicted", data=true + lag)
            g.attrs["model"] = "synthetic"
    return path
