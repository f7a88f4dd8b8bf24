"""Dataset generation: scenes -> ground truth -> HDF5, resumable, parallel and shardable.

Each episode is simulated by a worker process and written to its own part file
``OUT.parts/episode_NNNNN.h5`` (temporary name, then renamed, so a killed run loses at most
the episodes in flight). When every episode of the dataset is present, the parts are merged
into ``OUT`` (again through a temporary file). A rerun with the same settings skips episodes
already in ``OUT`` or in the parts folder; ``shard=(i, n)`` simulates only episodes with
``index % n == i``, so a cluster can split the work and any shard that finds the set complete
does the merge.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

import h5py
import numpy as np

from fluidmanip.config import dump_yaml, to_dict
from fluidmanip.data import episodes as E
from fluidmanip.errors import DataError
from fluidmanip.groundtruth.params import PBFParams


def scene_source(scene: str) -> dict:
    """Where episodes come from: a family name or a scene YAML file (its text is kept)."""
    path = Path(scene)
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise DataError(f"scene file {path} does not exist")
        from fluidmanip.scenes.config import load_scene_config

        cfg = load_scene_config(path)  # validates early, in the parent process
        return {"kind": "file", "name": cfg.name, "text": path.read_text()}
    from fluidmanip.scenes.catalog import get_family

    get_family(scene)
    return {"kind": "family", "name": scene}


def episode_config(source: dict, seed: int, index: int, spacing: float, frames: int | None):
    from fluidmanip.config import from_dict
    import yaml

    if source["kind"] == "family":
        from fluidmanip.scenes.catalog import generate_config

        cfg = generate_config(source["name"], seed, index, spacing)
    else:
        from fluidmanip.scenes.config import SceneConfig

        cfg = from_dict(SceneConfig, yaml.safe_load(source["text"]))
        cfg = dataclasses.replace(cfg, info={**cfg.info, "seed": seed, "episode": index})
    if frames is not None:
        cfg = dataclasses.replace(cfg, frames=frames)
    return cfg


def episode_params(params: PBFParams, cfg, particles: int) -> PBFParams:
    """The solver settings one episode runs with: the file's ``params`` for its particle count, with the
    scene's own viscosity and wall friction where ``cfg`` (a SceneConfig) sets them."""
    run = params.for_particle_count(particles)
    if cfg.viscosity is not None:
        run = dataclasses.replace(run, xsph=cfg.viscosity)
    if cfg.wall_friction is not None:
        run = dataclasses.replace(run, friction=cfg.wall_friction)
    return run


def file_meta(source: dict, seed: int, params: PBFParams, frames: int | None) -> dict:
    return {
        "scene": source["name"],
        "dt": 1.0 / 60.0,
        "spacing": params.spacing,
        "gravity": np.asarray(params.gravity, dtype=np.float64),
        "solver": to_dict(params),
        "generator": {**source, "seed": seed, "frames": frames},
    }


def simulate_episode(source: dict, seed: int, index: int, params_dict: dict, device: str, frames: int | None,
                     part_path: str) -> dict:
    """Worker: build, simulate and write one episode to ``part_path`` atomically."""
    from fluidmanip.config import from_dict
    from fluidmanip.groundtruth.solver import PBFSolver
    from fluidmanip.scenes.config import build_scene

    params = from_dict(PBFParams, params_dict)
    cfg = episode_config(source, seed, index, params.spacing, frames)
    scene = build_scene(cfg, params.spacing, params.rest_separation)
    run_params = episode_params(params, cfg, len(scene.particles))
    solver = PBFSolver(run_params, device)
    t0 = time.perf_counter()
    state = solver.init(scene)
    positions = np.empty((scene.frames, len(scene.particles), 3), dtype=np.float32)
    positions[0] = state.positions
    t1 = time.perf_counter()
    for t in range(1, scene.frames):
        state = solver.step(state, scene.poses[t])
        positions[t] = state.positions
    t2 = time.perf_counter()
    objects = [E.ObjectInfo(o.name, E.mesh_key(o.mesh), o.kinematic, o.plane) for o in scene.objects]
    meshes = {E.mesh_key(o.mesh): (o.vertices, o.faces) for o in scene.objects}
    meta = file_meta(source, seed, params, frames)
    meta["dt"] = cfg.dt
    tmp = part_path + f".{os.getpid()}.tmp"
    with h5py.File(tmp, "w") as f:
        E.write_root(f, meta)
        E.write_episode(f, index, positions, scene.poses, objects, meshes,
                        {"seed": seed, "config": dump_yaml(cfg), "scene": cfg.name, "viscosity": run_params.xsph, "friction": run_params.friction,
                         "substeps": run_params.substeps, "speed_clamped": solver.clamped_total})
    os.replace(tmp, part_path)
    return {"index": index, "particles": len(scene.particles), "settle_s": t1 - t0,
            "ms_per_frame": 1000.0 * (t2 - t1) / max(scene.frames - 1, 1), "speed_clamped": solver.clamped_total}


def _same_settings(path: Path, meta: dict) -> None:
    with E.EpisodeFile(path) as ef:
        have = ef.meta
    # Compare through JSON, the form in which the file stores them.
    if have.get("generator") != json.loads(json.dumps(meta["generator"])) or have.get("solver") != json.loads(json.dumps(meta["solver"])):
        raise DataError(f"{path} was generated with other settings (scene, seed, frames or solver); "
                        "use another --out or delete it")


def _stale(paths: list[Path], source: dict, seed: int, spacing: float, frames: int | None) -> list[int]:
    """Episodes in ``paths`` whose stored scene config is not what the source generates now (a changed family)."""
    import h5py
    import yaml

    from fluidmanip.scenes.config import scene_config_from_dict

    # Compared as parsed configs, so fields added to SceneConfig since (at their defaults) do not count.
    def norm(text: str) -> dict:
        return to_dict(scene_config_from_dict(yaml.safe_load(text)))

    bad = []
    for path in paths:
        with h5py.File(path, "r") as f:
            for name, g in f.get("episodes", {}).items():
                stored = g.attrs.get("config")
                stored = stored.decode() if isinstance(stored, bytes) else stored
                index = int(g.attrs.get("episode", name))
                if stored is not None and norm(stored) != to_dict(episode_config(source, seed, index, spacing, frames)):
                    bad.append(index)
    return sorted(bad)


def _present(out: Path, parts: Path, meta: dict) -> set[int]:
    done: set[int] = set()
    if out.exists():
        _same_settings(out, meta)
        with E.EpisodeFile(out) as ef:
            done |= {int(n) for n in ef.names}
    if parts.is_dir():
        for p in sorted(parts.glob("episode_*.h5")):
            try:
                with E.EpisodeFile(p) as ef:
                    names = ef.names
            except DataError:
                continue  # a corrupt part is simply redone
            _same_settings(p, meta)
            done |= {int(n) for n in names}
    return done


def merge(out: Path, parts: Path, meta: dict) -> None:
    """Write ``out`` from its previous content plus every part, atomically; then drop the parts."""
    lock = parts / ".merge-lock"
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return  # another shard is merging
    os.close(fd)
    tmp = out.with_name(out.name + f".{os.getpid()}.tmp")
    try:
        sources = ([out] if out.exists() else []) + sorted(parts.glob("episode_*.h5"))
        with h5py.File(tmp, "w") as dst:
            E.write_root(dst, meta)
            for src_path in sources:
                with E.EpisodeFile(src_path) as ef:
                    if src_path != out:
                        dst.attrs["dt"] = ef.meta["dt"]
                    for key in ef.f["meshes"]:
                        if key not in dst["meshes"]:
                            ef.f.copy(ef.f["meshes"][key], dst["meshes"], name=key)
                    for name in ef.names:
                        if name not in dst["episodes"]:
                            ef.f.copy(ef.f["episodes"][name], dst["episodes"], name=name)
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
    shutil.rmtree(parts, ignore_errors=True)


def generate(scene: str, episodes: int, seed: int, out: str | Path, device: str = "cpu", workers: int = 1,
             shard: tuple[int, int] = (0, 1), params: PBFParams | None = None, frames: int | None = None,
             progress: bool = True) -> dict:
    """Generate ``episodes`` episodes of ``scene`` (family name or YAML path) into ``out``.

    Returns a summary: episodes simulated now, skipped, whether ``out`` is complete, mean ms/frame.
    """
    params = params or PBFParams()
    out = Path(out)
    if episodes < 1:
        raise DataError("--episodes must be at least 1")
    k, n = shard
    if not 0 <= k < n:
        raise DataError(f"--shard {k}/{n} is invalid: use i/n with 0 <= i < n")
    source = scene_source(scene)
    meta = file_meta(source, seed, params, frames)
    out.parent.mkdir(parents=True, exist_ok=True)
    parts = out.with_name(out.name + ".parts")
    done = _present(out, parts, meta)
    stale = _stale(([out] if out.exists() else []) + (sorted(parts.glob("episode_*.h5")) if parts.is_dir() else []),
                   source, seed, params.spacing, frames) if done else []
    if stale:
        raise DataError(f"{out}: episodes {stale[:5]}{' ...' if len(stale) > 5 else ''} were generated from another version "
                        f"of scene '{source['name']}' (their scene configs differ from what it generates now); "
                        "delete the file (and its .parts folder) or use another --out")
    todo = [i for i in range(episodes) if i % n == k and i not in done]
    parts.mkdir(exist_ok=True)
    stats = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc=f"generate {source['name']}", unit="episode")
    args = [(source, seed, i, to_dict(params), device, frames, str(parts / f"episode_{i:05d}.h5")) for i in todo]
    if workers <= 1 or len(todo) <= 1:
        for a in args:
            stats.append(simulate_episode(*a))
            bar and bar.update()
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            futures = [pool.submit(simulate_episode, *a) for a in args]
            for fut in as_completed(futures):
                stats.append(fut.result())
                bar and bar.update()
    if bar:
        bar.close()
    present = _present(out, parts, meta)
    complete = all(i in present for i in range(episodes))
    if complete and any(parts.glob("episode_*.h5")):
        merge(out, parts, meta)
    elif complete:
        shutil.rmtree(parts, ignore_errors=True)
    return {
        "out": str(out),
        "simulated": len(stats),
        "skipped": len([i for i in range(episodes) if i % n == k]) - len(todo),
        "complete": complete,
        "missing": sorted(set(range(episodes)) - present),
        "ms_per_frame": float(np.mean([s["ms_per_frame"] for s in stats])) if stats else None,
        "particles": sorted({s["particles"] for s in stats}),
        # Particle-substeps whose speed the ground truth clamped to max_speed (0 unless something exploded).
        "speed_clamped": int(sum(s["speed_clamped"] for s in stats)),
    }
