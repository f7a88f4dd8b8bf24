"""``fluidmanip import``: another solver's particle trajectories into an episode file.

Each source folder (one per episode) holds one series of per-frame particle files
(:mod:`fluidmanip.interop.readers`); a scene YAML (the one ``fluidmanip generate`` takes) gives
the objects: their meshes, initial poses and motions, evaluated over the imported frame count at
the time step ``dt`` (the YAML's ``dt`` unless given, which must be the interval between the
solver's output frames). The YAML's ``frames`` and ``liquid`` entries are not used: the particles
come from the files. The result follows :mod:`fluidmanip.data.episodes` and trains like any
generated file.

Conversions, applied to the particle positions only (meshes and poses are already in
fluidmanip's frame, metres and z-up): ``scale`` multiplies (0.001 for a solver in millimetres);
``up="y"`` turns a y-up world (SPlisHSPlasH's default) into the z-up one by a +90 degree rotation
about x: ``(x, y, z) -> (x, -z, y)``. Particles are ordered by their ids where the files carry them,
else kept in file order, which then must not change between frames.

Every frame must hold the same particles (no emitters or deletion). The file is written through a
temporary name and renamed when complete.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import h5py
import numpy as np
from scipy.spatial import cKDTree

from fluidmanip.atomic import atomic_file
from fluidmanip.typed_config import dump_yaml
from fluidmanip.data import episodes
from fluidmanip.errors import ConfigError, DataError
from fluidmanip.interop.readers import list_frames, read_frame
from fluidmanip.scenes.scene_config import SceneConfig, initial_pose, load_scene_config, resolve_mesh
from fluidmanip.scenes.motions import make_motion

UP_AXES = ("z", "y")
GRAVITY = (0.0, 0.0, -9.81)


def _to_world(points: np.ndarray, scale: float, up: str) -> np.ndarray:
    p = np.asarray(points, np.float64) * scale
    if up == "y":
        p = np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=1)
    return p


def read_trajectory(folder: Path, pattern: str | None, scale: float, up: str, frames: int | None = None) -> tuple[np.ndarray, list[Path]]:
    """Positions ``[T, N, 3]`` float32 (m, z-up) of the series in ``folder`` and its files."""
    files = list_frames(folder, pattern)
    if frames is not None:
        files = files[:frames]
    first = read_frame(files[0])
    n = len(first.points)
    ref_ids = None if first.ids is None else np.sort(first.ids)
    if ref_ids is not None and len(np.unique(ref_ids)) != n:
        raise DataError(f"{files[0].name}: particle ids repeat; cannot follow particles from frame to frame")
    out = np.empty((len(files), n, 3), np.float32)
    for t, path in enumerate(files):
        fr = first if t == 0 else read_frame(path)
        if len(fr.points) != n:
            raise DataError(f"{path.name} has {len(fr.points)} particles, {files[0].name} has {n}: "
                            "trajectories with emitted or deleted particles cannot be imported")
        points = fr.points
        if ref_ids is not None:
            if fr.ids is None:
                raise DataError(f"{path.name} has no particle ids but {files[0].name} has")
            order = np.argsort(fr.ids, kind="stable")
            if not np.array_equal(fr.ids[order], ref_ids):
                raise DataError(f"{path.name} holds other particle ids than {files[0].name}")
            points = points[order]
        out[t] = _to_world(points, scale, up)
    return out, files


def estimate_spacing(points: np.ndarray) -> float:
    """The median nearest-neighbour distance of ``points`` ``[N, 3]`` (m): the lattice spacing of a
    settled liquid."""
    if len(points) < 2:
        raise DataError("one particle has no spacing; give --spacing")
    d, _ = cKDTree(points).query(points, k=2)
    return float(np.median(d[:, 1]))


def scene_objects(cfg: SceneConfig, frames: int, dt: float):
    """``(objects [Q], meshes {key: (V, F)}, poses [T, Q, 7])`` of a scene config over ``frames`` frames."""
    names = [o.name for o in cfg.objects]
    if len(set(names)) != len(names):
        raise ConfigError(f"scene {cfg.name!r}: object names must be unique, got {names}")
    objects, meshes, trajectories = [], {}, []
    for o in cfg.objects:
        if o.motion is not None and not o.kinematic:
            raise ConfigError(f"object {o.name!r} has a motion but is not kinematic; set kinematic: true")
        mesh = resolve_mesh(o.mesh, o.scale, o.thin_shell)
        key = episodes.mesh_key(o.mesh)
        objects.append(episodes.ObjectInfo(o.name, key, o.kinematic, o.plane))
        meshes[key] = (np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.int32))
        trajectories.append(make_motion(o.motion or {"type": "static"}, initial_pose(o), frames, dt))
    return objects, meshes, np.stack(trajectories, axis=1)


def import_episodes(sources: list[str | Path], scene: str | Path, out: str | Path, pattern: str | None = None,
                    dt: float | None = None, scale: float = 1.0, up: str = "z", spacing: float | None = None,
                    frames: int | None = None) -> dict:
    """Write one episode per folder of ``sources`` into the episode file ``out``; returns a summary."""
    if up not in UP_AXES:
        raise ConfigError(f"--up must be one of {', '.join(UP_AXES)}, got {up!r}")
    if not scale > 0:
        raise ConfigError(f"--scale must be positive, got {scale}")
    if dt is not None and not dt > 0:
        raise ConfigError(f"--dt must be positive (seconds between output frames), got {dt}")
    if spacing is not None and not spacing > 0:
        raise ConfigError(f"--spacing must be positive (m), got {spacing}")
    if frames is not None and frames < 1:
        raise ConfigError(f"--frames must be at least 1, got {frames}")
    if not sources:
        raise DataError("give at least one folder of particle files")
    scene = Path(scene)
    cfg = load_scene_config(scene)
    dt = float(dt if dt is not None else cfg.dt)
    trajectories = [read_trajectory(Path(s), pattern, scale, up, frames) for s in sources]
    spacing = float(spacing if spacing is not None else estimate_spacing(trajectories[0][0][0]))
    source_format = sorted({files[0].suffix.lower().lstrip(".") for _, files in trajectories})
    meta = {
        "scene": cfg.name,
        "dt": dt,
        "spacing": spacing,
        "gravity": np.asarray(GRAVITY, np.float64),
        "solver": {"kind": "imported", "formats": source_format},
        "generator": {"kind": "import", "scene_file": str(scene), "text": scene.read_text(),
                      "sources": [str(s) for s in sources], "pattern": pattern, "scale": scale, "up": up},
    }
    summary = {"out": str(out), "episodes": [], "dt": dt, "spacing": spacing}
    with atomic_file(out, ".h5") as tmp, h5py.File(tmp, "w") as f:
        episodes.write_root(f, meta)
        for index, (src, (positions, files)) in enumerate(zip(sources, trajectories)):
            t = len(positions)
            objects, meshes, poses = scene_objects(cfg, t, dt)
            ep_cfg = dataclasses.replace(cfg, frames=t, dt=dt, info={**cfg.info, "imported_from": str(src)})
            episodes.write_episode(f, index, positions, poses, objects, meshes,
                            {"seed": 0, "config": dump_yaml(ep_cfg), "scene": cfg.name, "source": str(src),
                             "source_files": json.dumps([files[0].name, files[-1].name])})
            summary["episodes"].append({"source": str(src), "frames": t, "particles": int(positions.shape[1])})
    return summary
