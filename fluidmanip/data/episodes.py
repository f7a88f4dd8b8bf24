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


def attr_text(x) -> str:
    """An HDF5 attribute (bytes or str) as str."""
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
    if attr_text(f.attrs.get("format", "")) != fmt:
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
            try:
                meta[k] = json.loads(attr_text(meta[k]))
            except ValueError:
                raise DataError(f"{f.filename}: root attribute {k!r} is not valid JSON") from None
    for k in ("format", "scene", "package_version"):
        if k in meta:
            meta[k] = attr_text(meta[k])
    return meta


def complete_episodes(f: h5py.File) -> list[str]:
    """Names of the episodes whose ``complete`` flag is set, sorted."""
    if not isinstance(f.get("episodes"), h5py.Group):
        return []
    return sorted(n for n, g in f["episodes"].items() if isinstance(g, h5py.Group) and bool(g.attrs.get("complete", False)))


def _layout_problems(f: h5py.File, name: str) -> tuple[list[str], bool]:
    """What is wrong with the layout of episode ``name`` (datasets, shapes, attributes, meshes), read without
    its values, and whether it is so wrong (a dataset or object attribute missing, positions not ``[T, N, 3]``)
    that its values cannot be checked."""
    g = f["episodes"][name]
    missing = [ds for ds in ("positions", "poses") if ds not in g or not isinstance(g[ds], h5py.Dataset)]
    missing += [a for a in _OBJECT_ATTRS if a not in g.attrs]
    if missing:
        return [f"episode {name}: missing {', '.join(missing)}"], True
    pos, poses = g["positions"], g["poses"]
    if pos.ndim != 3 or pos.shape[2] != 3:
        return [f"episode {name}: positions have shape {pos.shape}, expected [T, N, 3]"], True
    problems = []
    lengths = {a: len(np.atleast_1d(g.attrs[a])) for a in _OBJECT_ATTRS}
    if len(set(lengths.values())) != 1:
        problems.append(f"episode {name}: the object attributes disagree on the object count "
                        f"({', '.join(f'{a} {n}' for a, n in lengths.items())})")
    q = lengths["object_names"]
    if poses.shape != (pos.shape[0], q, 7):
        problems.append(f"episode {name}: poses have shape {poses.shape}, expected {(pos.shape[0], q, 7)} "
                        f"(positions have {pos.shape[0]} frames, {q} objects are named)")
    for attr, have in (("frames", pos.shape[0]), ("particles", pos.shape[1])):
        if attr in g.attrs and int(g.attrs[attr]) != have:
            problems.append(f"episode {name}: attribute {attr} = {int(g.attrs[attr])} but positions hold {have}")
    if pos.shape[0] < 1 or pos.shape[1] < 1:
        problems.append(f"episode {name}: positions have shape {pos.shape}: no frames or no particles")
    meshes = f.get("meshes")
    for m in np.atleast_1d(g.attrs["object_meshes"]):
        key = attr_text(m)
        if meshes is None or key not in meshes or "vertices" not in meshes[key] or "faces" not in meshes[key]:
            problems.append(f"episode {name}: mesh {key!r} missing from /meshes")
    return problems, False


def check_layout(f: h5py.File, name: str, path: str | Path = "the file") -> None:
    """Raise :class:`DataError` naming the first thing wrong with the layout of episode ``name`` (no values read)."""
    problems, _ = _layout_problems(f, name)
    if problems:
        raise DataError(f"{path}: {problems[0]}; run `fluidmanip inspect {path}`")


_OBJECT_ATTRS = ("object_names", "object_meshes", "object_kinematic", "object_plane")


def read_episode(f: h5py.File, name: str, path: str | Path = "the file") -> Episode:
    """Episode ``name`` of ``f``; a malformed layout or non-finite positions or poses raise :class:`DataError`."""
    check_layout(f, name, path)
    g = f["episodes"][name]
    objects = tuple(
        ObjectInfo(attr_text(n), attr_text(m), bool(k), bool(p))
        for n, m, k, p in zip(g.attrs["object_names"], g.attrs["object_meshes"], g.attrs["object_kinematic"], g.attrs["object_plane"])
    )
    meshes = {o.mesh: (f["meshes"][o.mesh]["vertices"][()], f["meshes"][o.mesh]["faces"][()]) for o in objects}
    attrs = {k: (attr_text(v) if isinstance(v, (bytes, str)) else v) for k, v in g.attrs.items()}
    positions, poses = g["positions"][()], g["poses"][()]
    for what, values in (("positions", positions), ("poses", poses)):
        where = first_nonfinite(values)
        if where is not None:
            raise DataError(f"{path}: episode {name} has non-finite {what} (NaN or inf, first at frame {where}); "
                            "regenerate it or drop the episode")
    for key, (v, _) in meshes.items():
        if not np.isfinite(v).all():
            raise DataError(f"{path}: mesh {key!r} has non-finite vertices")
    return Episode(name, positions, poses, objects, meshes, attrs)


def first_nonfinite(values: np.ndarray) -> int | None:
    """The first index along axis 0 of ``values`` holding a NaN or inf, or None when all are finite."""
    ok = np.isfinite(values).reshape(len(values), -1).all(axis=1) if len(values) else np.ones(0, bool)
    return None if ok.all() else int(np.argmin(ok))


def check_root(f: h5py.File, meta: dict, path: str | Path, kind: str = "episode") -> None:
    """Raise :class:`DataError` when ``f`` lacks a root attribute or its meshes / episodes groups, or when its
    ``dt`` or ``spacing`` is not a positive number (``meta``: :func:`read_meta` of ``f``)."""
    lacking = [k for k in _ROOT_ATTRS if k not in meta] + \
        [f"/{g}" for g in ("meshes", "episodes") if not isinstance(f.get(g), h5py.Group)]
    if lacking:
        raise DataError(f"{path} is a partial {kind} file: it lacks {', '.join(lacking)}; "
                        f"run `fluidmanip inspect {path}` and make it again")
    for k in ("dt", "spacing"):
        value = np.asarray(meta[k], dtype=np.float64)
        if value.shape != () or not np.isfinite(value) or value <= 0:
            raise DataError(f"{path}: root attribute {k} = {meta[k]} is not a positive number")


class EpisodeFile:
    """Read-only access: ``with EpisodeFile(path) as ef: ep = ef.load(ef.names[0])``."""

    def __init__(self, path: str | Path, strict: bool = True):
        """``strict``: a file lacking a root attribute or the meshes / episodes groups raises :class:`DataError`
        (``False`` opens it anyway, for :func:`validate` to list what is wrong)."""
        self.path = Path(path)
        self.f = open_file(self.path)
        try:
            self.meta = read_meta(self.f)
            if strict:
                check_root(self.f, self.meta, self.path)
        except BaseException:
            self.f.close()
            raise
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
        """Episode by position in the file (int) or by name (str); raises :class:`DataError` when there is none."""
        if isinstance(name, (int, np.integer)) and not isinstance(name, bool):
            if not 0 <= name < len(self.names):
                raise DataError(f"{self.path} has {len(self.names)} complete episode(s); episode position {int(name)} "
                                f"is out of range (use 0 .. {len(self.names) - 1})" if self.names else
                                f"{self.path} holds no complete episode")
            name = self.names[int(name)]
        if name not in self.names:
            raise DataError(f"{self.path} has no complete episode {name!r}")
        return read_episode(self.f, name, self.path)


def validate(path: str | Path, check_values: bool = True) -> tuple[dict, list[str]]:
    """Check a file against the schema; returns ``(summary, problems)`` (problems empty when valid)."""
    problems: list[str] = []
    with EpisodeFile(path, strict=False) as ef:
        f, meta = ef.f, ef.meta
        for k in _ROOT_ATTRS:
            if k not in f.attrs:
                problems.append(f"missing root attribute {k!r}")
        for k in ("dt", "spacing"):
            if k in meta and not (np.asarray(meta[k]).shape == () and np.isfinite(meta[k]) and meta[k] > 0):
                problems.append(f"root attribute {k} = {meta[k]} is not a positive number")
        if "episodes" not in f:
            problems.append("missing group /episodes")
        if "meshes" not in f:
            problems.append("missing group /meshes")
        incomplete = sorted(set(f["episodes"]) - set(ef.names)) if "episodes" in f else []
        if incomplete:
            problems.append(f"{len(incomplete)} incomplete episode(s): {', '.join(incomplete[:5])}")
        counts, frames, objects = [], set(), set()
        for name in ef.names:
            g = f["episodes"][name]
            layout, fatal = _layout_problems(f, name)
            problems += layout
            if fatal:
                continue
            pos, poses = g["positions"], g["poses"]
            if check_values:
                p = pos[()]
                where = first_nonfinite(p)
                if where is not None:
                    problems.append(f"episode {name}: non-finite positions (first at frame {where})")
                pv = poses[()]
                where = first_nonfinite(pv)
                if where is not None:
                    problems.append(f"episode {name}: non-finite poses (first at frame {where})")
                elif pv.size:
                    qn = np.linalg.norm(pv[..., 3:], axis=-1)
                    if np.abs(qn - 1).max() > 1e-4:
                        problems.append(f"episode {name}: pose quaternions are not unit length")
            counts.append(pos.shape[1])
            frames.add(pos.shape[0])
            objects.add(", ".join(f"{attr_text(n)}({'kinematic' if k else 'stationary'})"
                                  for n, k in zip(g.attrs["object_names"], g.attrs["object_kinematic"])))
        summary = {
            "path": str(path),
            "scene": meta.get("scene"),
            "episodes": len(ef.names),
            "frames": sorted(frames),
            "particles": [int(min(counts)), int(max(counts))] if counts else [],
            "objects": sorted(objects),
            "meshes": {k: int(f["meshes"][k]["vertices"].shape[0]) for k in f["meshes"]
                       if "vertices" in f["meshes"][k]} if "meshes" in f else {},
            "dt": float(meta.get("dt", float("nan"))),
            "spacing": float(meta.get("spacing", float("nan"))),
            "package_version": meta.get("package_version"),
            "size_mb": round(os.path.getsize(path) / 1e6, 2),
        }
    return summary, problems
