"""Single-file NumPy export: every exported episode of a file in one ``.npz``.

Keys (``np.load(path)`` reads them; no pickled objects, so ``allow_pickle`` stays False)::

    dt, spacing                  [] float64: seconds per frame, lattice spacing (m)
    gravity                      [3] float64 (m/s^2)
    episodes                     [E] str: the episode names, in file order
    <episode>/positions          [T, N, 3] float32, world frame, m (the ground truth)
    <episode>/predicted          [T, N, 3] float32 (rollout files only, unless exporting predictions)
    <episode>/frames             [T] int64: the source frame of each exported frame
    <episode>/poses              [T, Q, 7] float64 [px, py, pz, qx, qy, qz, qw] (x_world = R(q) x_body + p)
    <episode>/object_names       [Q] str
    <episode>/object_meshes      [Q] str: keys of meshes/ below
    <episode>/object_kinematic   [Q] bool
    <episode>/object_plane       [Q] bool
    meshes/<key>/vertices        [V, 3] float32, body frame, m
    meshes/<key>/faces           [F, 3] int32

The archive is written one array at a time (an episode is never held twice in memory), into a
temporary file renamed at the end.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from fluidmanip.atomic import atomic_file


class NpzWriter:
    """Arrays added one by one to an uncompressed ``.npz`` archive at ``path``."""

    def __init__(self, path: Path):
        self.zf = zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED, allowZip64=True)
        self.keys: set[str] = set()

    def add(self, key: str, array) -> None:
        if key in self.keys:
            raise ValueError(f"duplicate npz key {key!r}")
        self.keys.add(key)
        with self.zf.open(key + ".npy", "w", force_zip64=True) as fh:
            np.lib.format.write_array(fh, np.asanyarray(array), allow_pickle=False)

    def close(self) -> None:
        self.zf.close()


def _stack(reader, frames: list[int]) -> np.ndarray:
    out = np.empty((len(frames), reader.particles, 3), np.float32)
    for i, t in enumerate(frames):
        out[i] = reader[t]
    return out


def export_file(tf, names: list[str], frames_of, out: Path, predicted_only: bool = False) -> Path:
    """Write episodes ``names`` of the open :class:`TrajectoryFile` ``tf`` to ``out`` (a ``.npz`` path).

    ``frames_of(ep)`` gives the frames to export of an episode. ``predicted_only``: a rollout's
    predictions go to ``positions`` (and no ``predicted`` key is written).
    """
    with atomic_file(out, ".npz") as tmp:
        w = NpzWriter(tmp)
        try:
            w.add("dt", np.float64(tf.dt))
            w.add("spacing", np.float64(tf.spacing))
            w.add("gravity", np.asarray(tf.meta.get("gravity", (0.0, 0.0, -9.81)), np.float64))
            w.add("episodes", np.array(names, dtype=str))
            meshes: dict = {}
            for name in names:
                ep = tf.episode(name)
                frames = frames_of(ep)
                w.add(f"{name}/positions", _stack(ep.reader(predicted=predicted_only), frames))
                if ep.predicted is not None and not predicted_only:
                    w.add(f"{name}/predicted", _stack(ep.reader(predicted=True), frames))
                w.add(f"{name}/frames", np.asarray(frames, np.int64))
                w.add(f"{name}/poses", ep.poses[frames])
                w.add(f"{name}/object_names", np.array([o.name for o in ep.objects], dtype=str))
                w.add(f"{name}/object_meshes", np.array([o.mesh for o in ep.objects], dtype=str))
                w.add(f"{name}/object_kinematic", np.array([o.kinematic for o in ep.objects], dtype=bool))
                w.add(f"{name}/object_plane", np.array([o.plane for o in ep.objects], dtype=bool))
                meshes.update(ep.meshes)
            for key, (v, f) in sorted(meshes.items()):
                w.add(f"meshes/{key}/vertices", np.asarray(v, np.float32))
                w.add(f"meshes/{key}/faces", np.asarray(f, np.int32))
        finally:
            w.close()
    return out
