"""HDF5 episode files: the schema, writing, reading and validation.

Schema (``format = "fluidmanip.episodes"``, ``format_version = 1``)::

    /                          attrs: format, format_version, package_version, scene, dt, spacing,
                                      gravity [3], solver (JSON of PBFParams), generator (JSON: how the
                                      episodes were made: scene family or scene file text, seed)
    /meshes/<key>/vertices     [V, 3] float32, body frame, metres
    /meshes/<key>/faces        [F, 3] int32
    /episodes/<00000>/positions  [T, N, 3] float32, world frame, metres (frame 0 = first recorded state)
    /episodes/<00000>/poses      [T, Q, 7] float64 object poses [px, py, pz, qx, qy, qz, qw]
    /episodes/<00000>          attrs: episode, seed, frames, particles, config (YAML of its SceneConfig),
                                      viscosity (the XSPH c used), substeps,
                                      object_names [Q], object_meshes [Q] (keys into /meshes),
                                      object_kinematic [Q] bool, object_plane [Q] bool, complete = True

Meshes are stored once per file however many episodes use them. An episode group counts
only when its ``complete`` attribute is set, which happens after all of its data are written.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from fluidmanip import __version__
from fluidmanip.errors import DataError

FORMAT = "fluidmanip.episodes"
FORMAT_VERSION = 1
_ROOT_ATTRS = ("format", "format_version", "package_version", "scene", "dt", "spacing", "gravity", "solver", "generator")


@dataclass(frozen=True, eq=False)
class ObjectInfo:
    name: str
    mesh: str  # key into the file's meshes
    kinematic: bool
    plane: bool


@dataclass(frozen=True, eq=False)
class Episode:
    """One episode read from a file.

    Attributes:
        positions: ``[T, N, 3]`` float32 particle positions (world, m).
        poses: ``[T, Q, 7]`` float64 object poses.
        objects: the ``Q`` objects in pose order.
        meshes: mesh key -> ``(vertices [V, 3] float32 body frame, faces [F, 3] int32)``.
        attrs: the episode's attributes (seed, config, ...).
    """

    name: str
    positions: np.ndarray
    poses: np.ndarray
    objects: tuple[ObjectInfo, ...]
    meshes: dict
    attrs: dict

    def mesh_of(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self.meshes[self.objects[k].mesh]


def mesh_key(ref: str) -> str:
    """HDF5-safe key of a mesh reference (catalog name or file path)."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in ref)


def episode_name(index: int) -> str:
    return f"{index:05d}"


def write_root(f: h5py.File, meta: dict) -> None:
    f.attrs["format"] = FORMAT
    f.attrs["format_version"] = FORMAT_VERSION
    f.attrs["package_version"] = __version__
    for k in ("scene", "dt", "spacing", "gravity"):
        f.attrs[k] = meta[k]
    f.attrs["solver"] = json.dumps(meta["solver"], sort_keys=True)
    f.attrs["generator"] = json.dumps(meta["generator"], sort_keys=True)
    f.require_group("meshes")
    f.require_group("episodes")


def write_episode(f: h5py.File, index: int, positions: np.ndarray, poses: np.ndarray, objects: list[ObjectInfo],
                  meshes: dict, attrs: dict) -> None:
    """Add episode ``index`` (and any meshes the file lacks); ``complete`` is set last."""
    for key, (v, fc) in meshes.items():
        if key not in f["meshes"]:
            g = f["meshes"].create_group(key)
            g.create_dataset("vertices", data=np.asarray(v, np.float32))
            g.create_dataset("faces", data=np.asarray(fc, np.int32))
    name = episode_name(index)
    if name in f["episodes"]:
        del f["episodes"][name]
    g = f["episodes"].create_group(name)
    t, n, _ = positions.shape
    g.create_dataset("positions", data=np.asarray(positions, np.float32), compression="gzip", compression_opts=1,
                     shuffle=True, chunks=(min(t, 16), n, 3))
    g.create_dataset("poses", data=np.asarray(poses, np.float64))
    g.attrs["episode"] = index
    g.attrs["frames"] = t
    g.attrs["particles"] = n
    for k, v in attrs.items():
        g.attrs[k] = v
    g.attrs["object_names"] = [o.name for o in objects]
    g.attrs["object_meshes"] = [o.mesh for o in objects]
    g.attrs["object_kinematic"] = np.array([o.kinematic for o in objects], dtype=bool)
    g.attrs["object_plane"] = np.array([o.plane for o in objects], dtype=bool)
    g.attrs["complete"] = True


def _str(x) -> str:
    return x.decode() if isinstance(x, bytes) else str(x)


def open_file(path: str | Path, fmt: str = FORMAT, kind: str = "episode", make: str = "fluidmanip generate") -> h5py.File:
    """Open a fluidmanip file of format ``fmt`` for reading; a missing, corrupt or foreign file raises DataError."""
    path = Path(path)
    if not path.exists():
        raise DataError(f"{path} does not exist")
    try:
        f = h5py.File(path, "r")
    except OSError:
        raise DataError(f"{path} is not a readable HDF5 file (corrupt or truncated?); make it again with `{make}`") from None
    if _str(f.attrs.get("format", "")) != fmt:
        f.close()
        raise DataError(f"{path} is not a fluidmanip {kind} file (no format={fmt!r} attribute); make one with `{make}`")
    version = int(f.attrs.get("format_version", -1))
    if version > FORMAT_VERSION:
        f.close()
        raise DataError(f"{path} has format version {version}; this fluidmanip reads up to {FORMAT_VERSION}: upgrade fluidmanip")
    return f


def read_meta(f: h5py.File) -> dict:
    meta = {k: f.attrs[k] for k in _ROOT_ATTRS if k in f.attrs}
    for k in ("solver", "generator"):
        if k in meta:
            meta[k] = json.loads(_str(meta[k]))
    for k in ("format", "scene", "package_version"):
        if k in meta:
            meta[k] = _str(meta[k])
    return meta


def complete_episodes(f: h5py.File) -> list[str]:
    """Names of the episodes whose ``complete`` flag is set, sorted."""
    if "episodes" not in f:
        return []
    return sorted(n for n, g in f["episodes"].items() if bool(g.attrs.get("complete", False)))


def read_episode(f: h5py.File, name: str) -> Episode:
    g = f["episodes"][name]
    objects = tuple(
        ObjectInfo(_str(n), _str(m), bool(k), bool(p))
        for n, m, k, p in zip(g.attrs["object_names"], g.attrs["object_meshes"], g.attrs["object_kinematic"], g.attrs["object_plane"])
    )
    meshes = {o.mesh: (f["meshes"][o.mesh]["vertices"][()], f["meshes"][o.mesh]["faces"][()]) for o in objects}
    attrs = {k: (_str(v) if isinstance(v, (bytes, str)) else v) for k, v in g.attrs.items()}
    return Episode(name, g["positions"][()], g["poses"][()], objects, meshes, attrs)


class EpisodeFile:
    """Read-only access: ``with EpisodeFile(path) as ef: ep = ef.load(ef.names[0])``."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.f = open_file(self.path)
        self.meta = read_meta(self.f)
        self.names = complete_episodes(self.f)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        self.f.close()

    def __len__(self):
        return len(self.names)

    def load(self, name: str | int) -> Episode:
        if isinstance(name, int):
            name = self.names[name]
        if name not in self.names:
            raise DataError(f"{self.path} has no complete episode {name!r}")
        return read_episode(self.f, name)


def validate(path: str | Path, check_values: bool = True) -> tuple[dict, list[str]]:
    """Check a file against the schema; returns ``(summary, problems)`` (problems empty when valid)."""
    problems: list[str] = []
    with EpisodeFile(path) as ef:
        f, meta = ef.f, ef.meta
        for k in _ROOT_ATTRS:
            if k not in f.attrs:
                problems.append(f"missing root attribute {k!r}")
        incomplete = sorted(set(f["episodes"]) - set(ef.names)) if "episodes" in f else []
        if incomplete:
            problems.append(f"{len(incomplete)} incomplete episode(s): {', '.join(incomplete[:5])}")
        counts, frames, objects = [], set(), set()
        for name in ef.names:
            g = f["episodes"][name]
            for ds in ("positions", "poses"):
                if ds not in g:
                    problems.append(f"episode {name}: missing {ds}")
            if problems and problems[-1].startswith(f"episode {name}"):
                continue
            pos, poses = g["positions"], g["poses"]
            if pos.ndim != 3 or pos.shape[2] != 3:
                problems.append(f"episode {name}: positions have shape {pos.shape}, expected [T, N, 3]")
                continue
            q = len(g.attrs.get("object_names", []))
            if poses.shape != (pos.shape[0], q, 7):
                problems.append(f"episode {name}: poses have shape {poses.shape}, expected {(pos.shape[0], q, 7)}")
            for m in g.attrs.get("object_meshes", []):
                if _str(m) not in f["meshes"]:
                    problems.append(f"episode {name}: mesh {_str(m)!r} missing from /meshes")
            if check_values:
                p = pos[()]
                if not np.isfinite(p).all():
                    problems.append(f"episode {name}: non-finite positions")
                qn = np.linalg.norm(poses[()][..., 3:], axis=-1)
                if np.abs(qn - 1).max() > 1e-4:
                    problems.append(f"episode {name}: pose quaternions are not unit length")
            counts.append(pos.shape[1])
            frames.add(pos.shape[0])
            objects.add(", ".join(f"{_str(n)}({'kinematic' if k else 'stationary'})"
                                  for n, k in zip(g.attrs["object_names"], g.attrs["object_kinematic"])))
        summary = {
            "path": str(path),
            "scene": meta.get("scene"),
            "episodes": len(ef.names),
            "frames": sorted(frames),
            "particles": [int(min(counts)), int(max(counts))] if counts else [],
            "objects": sorted(objects),
            "meshes": {k: int(f["meshes"][k]["vertices"].shape[0]) for k in f["meshes"]} if "meshes" in f else {},
            "dt": float(meta.get("dt", float("nan"))),
            "spacing": float(meta.get("spacing", float("nan"))),
            "package_version": meta.get("package_version"),
            "size_mb": round(os.path.getsize(path) / 1e6, 2),
        }
    return summary, problems
