"""Episode files and rollout files alike, read lazily, frame by frame.

The viewer and the exporters need one frame (or a few) at a time of trajectories that may be
``[415, 16000, 3]`` and gzip-compressed in chunks of 16 frames: reading ``ds[t]`` for every ``t``
would decompress each chunk 16 times. :class:`FrameReader` reads whole chunks and keeps the last
few, so sequential playback and random seeks both cost at most one chunk decompression.

Both file kinds follow :mod:`fluidmanip.data.episodes`; a rollout file (``format =
"fluidmanip.rollouts"``, written by :mod:`fluidmanip.rollout`) also holds ``predicted`` ``[T, N, 3]``
in each episode group.

Units and frames: positions in metres, world frame; poses ``[T, Q, 7]`` as everywhere; speeds in m/s.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from fluidmanip.data import episodes
from fluidmanip.errors import DataError

# The format fluidmanip.rollout writes (not imported from there: that module pulls in torch).
ROLLOUT_FORMAT = "fluidmanip.rollouts"


class FrameReader:
    """Frame ``t`` ``[N, 3]`` float32 of a ``[T, N, 3]`` dataset, read a chunk of frames at a time.

    ``cached_chunks`` whole chunks are kept (least recently used goes first); one reader is not
    thread-safe, so give each thread its own.
    """

    def __init__(self, dataset: h5py.Dataset, cached_chunks: int = 3, allow_nonfinite: bool = False):
        """``allow_nonfinite``: hand out NaN / inf as they are (a diverged prediction, shown up to where it
        diverged) instead of raising :class:`DataError` for them (recorded data must be finite)."""
        if dataset.ndim != 3 or dataset.shape[2] != 3:
            raise DataError(f"{dataset.name} has shape {dataset.shape}, expected [T, N, 3]")
        self.dataset = dataset
        self.frames = int(dataset.shape[0])
        self.particles = int(dataset.shape[1])
        self.chunk = int(dataset.chunks[0]) if dataset.chunks else min(self.frames, 16)
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()
        self._keep = max(1, int(cached_chunks))
        self._allow_nonfinite = allow_nonfinite

    def __len__(self) -> int:
        return self.frames

    def __getitem__(self, t: int) -> np.ndarray:
        t = int(t)
        if not 0 <= t < self.frames:
            raise IndexError(f"frame {t} is outside [0, {self.frames})")
        c = t // self.chunk
        block = self._cache.get(c)
        if block is None:
            block = np.asarray(self.dataset[c * self.chunk:(c + 1) * self.chunk], dtype=np.float32)
            bad = None if self._allow_nonfinite else episodes.first_nonfinite(block)
            if bad is not None:
                raise DataError(f"{self.dataset.file.filename}: {self.dataset.name} holds NaN or inf at frame "
                                f"{c * self.chunk + bad}; run `fluidmanip inspect` on the file")
            self._cache[c] = block
            while len(self._cache) > self._keep:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(c)
        return block[t - c * self.chunk]

    def velocity(self, t: int, dt: float) -> np.ndarray:
        """Finite-difference velocity ``[N, 3]`` (m/s) at frame ``t``: backward, forward at frame 0."""
        if self.frames < 2:
            return np.zeros((self.particles, 3), np.float32)
        a, b = (t - 1, t) if t > 0 else (0, 1)
        return (self[b] - self[a]) / np.float32(dt)

    def speed(self, t: int, dt: float) -> np.ndarray:
        """Particle speeds ``[N]`` (m/s) at frame ``t`` (see :meth:`velocity`)."""
        return np.linalg.norm(self.velocity(t, dt), axis=1)


@dataclass(frozen=True, eq=False)
class EpisodeView:
    """One episode with its trajectories left on disk.

    Attributes:
        name: the episode's group name (``"00003"``).
        positions: ``[T, N, 3]`` dataset of the recorded (ground-truth) positions.
        predicted: ``[T, N, 3]`` dataset of a rollout's predictions, or None in an episode file.
        poses: ``[T, Q, 7]`` float64 object poses (loaded: small).
        objects: the ``Q`` objects in pose order.
        meshes: mesh key -> ``(vertices [V, 3] float32 body frame, faces [F, 3] int32)``.
        attrs: the episode group's attributes.
    """

    name: str
    positions: h5py.Dataset
    predicted: h5py.Dataset | None
    poses: np.ndarray
    objects: tuple[episodes.ObjectInfo, ...]
    meshes: dict
    attrs: dict

    @property
    def frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def particles(self) -> int:
        return int(self.positions.shape[1])

    def mesh_of(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self.meshes[self.objects[k].mesh]

    def reader(self, predicted: bool = False, cached_chunks: int = 3) -> FrameReader:
        """A new :class:`FrameReader` over the ground truth or (``predicted``) the prediction."""
        if predicted and self.predicted is None:
            raise DataError(f"episode {self.name} has no predictions: give a rollout file (`fluidmanip rollout`)")
        return FrameReader(self.predicted if predicted else self.positions, cached_chunks, allow_nonfinite=predicted)


class TrajectoryFile:
    """An episode file or a rollout file, opened for lazy reading.

    ``with TrajectoryFile(path) as tf: ep = tf.episode(tf.names[0]); frame = ep.reader()[10]``.
    ``is_rollout`` tells whether episodes carry ``predicted``; ``meta`` is the root metadata
    (``dt``, ``spacing``, ``gravity``, ``scene``, ...).
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.exists():
            raise DataError(f"{self.path} does not exist")
        try:
            with h5py.File(self.path, "r") as f:
                fmt = episodes.attr_text(f.attrs.get("format", ""))
        except OSError:
            raise DataError(f"{self.path} is not a readable HDF5 file (corrupt or truncated?)") from None
        if fmt == ROLLOUT_FORMAT:
            self.f = episodes.open_file(self.path, ROLLOUT_FORMAT, "rollout", "fluidmanip rollout")
        else:
            self.f = episodes.open_file(self.path)
        self.is_rollout = fmt == ROLLOUT_FORMAT
        try:
            self.meta = episodes.read_meta(self.f)
            episodes.check_root(self.f, self.meta, self.path, "rollout" if self.is_rollout else "episode")
        except BaseException:
            self.f.close()
            raise
        self.names = episodes.complete_episodes(self.f)
        if not self.names:
            self.f.close()
            raise DataError(f"{self.path} holds no complete episode")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        self.f.close()

    @property
    def dt(self) -> float:
        return float(self.meta.get("dt", 1.0 / 60.0))

    @property
    def spacing(self) -> float:
        return float(self.meta.get("spacing", 0.006))

    def name_of(self, episode: int | str) -> str:
        """The group name of an episode given by position in the file (int) or by name (str)."""
        if isinstance(episode, str):
            if episode not in self.names:
                raise DataError(f"{self.path} has no complete episode {episode!r} (it has {', '.join(self.names[:8])}"
                                f"{', ...' if len(self.names) > 8 else ''})")
            return episode
        if not 0 <= episode < len(self.names):
            raise DataError(f"{self.path} has {len(self.names)} episode(s); episode position {episode} is out of range")
        return self.names[episode]

    def episode(self, episode: int | str) -> EpisodeView:
        name = self.name_of(episode)
        g = self.f["episodes"][name]
        episodes.check_layout(self.f, name, self.path)
        if self.is_rollout and "predicted" not in g:
            raise DataError(f"{self.path}: episode {name} has no 'predicted' dataset; write it again with `fluidmanip rollout`")
        objects = tuple(
            episodes.ObjectInfo(episodes.attr_text(n), episodes.attr_text(m), bool(k), bool(p))
            for n, m, k, p in zip(g.attrs["object_names"], g.attrs["object_meshes"], g.attrs["object_kinematic"],
                                  g.attrs["object_plane"])
        )
        try:
            meshes = {o.mesh: (self.f["meshes"][o.mesh]["vertices"][()], self.f["meshes"][o.mesh]["faces"][()])
                      for o in objects}
        except KeyError as exc:
            raise DataError(f"{self.path}: episode {name} names a mesh missing from /meshes ({exc})") from None
        attrs = {k: (episodes.attr_text(v) if isinstance(v, (bytes, str)) else v) for k, v in g.attrs.items()}
        poses = np.asarray(g["poses"][()], dtype=np.float64)
        bad = episodes.first_nonfinite(poses)
        if bad is not None:
            raise DataError(f"{self.path}: episode {name} has non-finite poses (NaN or inf, first at frame {bad})")
        positions = g["positions"]
        predicted = g["predicted"] if self.is_rollout else None
        if positions.ndim != 3 or positions.shape[2] != 3 or poses.shape != (positions.shape[0], len(objects), 7):
            raise DataError(f"{self.path}: episode {name} has positions {positions.shape} and poses {poses.shape}, "
                            f"expected [T, N, 3] and [T, {len(objects)}, 7]")
        if predicted is not None and predicted.shape[1:] != positions.shape[1:]:
            raise DataError(f"{self.path}: episode {name} predicts {predicted.shape[1]} particles but records {positions.shape[1]}")
        return EpisodeView(name, positions, predicted, poses, objects, meshes, attrs)
