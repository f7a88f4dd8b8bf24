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

import contextlib
import dataclasses
import json
import math
import os
import shutil
import socket
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

import h5py
import numpy as np

from fluidmanip.atomic import atomic_file, pid_alive, remove_stale_temporaries, require_space
from fluidmanip.typed_config import dump_yaml, to_dict
from fluidmanip.data import episodes as episode_format
from fluidmanip.errors import ConfigError, DataError, NonFiniteError, ResourceError
from fluidmanip.groundtruth.params import PBFParams


def scene_source(scene: str) -> dict:
    """Where episodes come from: a family name or a scene YAML file (its text is kept)."""
    path = Path(scene)
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise DataError(f"scene file {path} does not exist")
        from fluidmanip.scenes.scene_config import load_scene_config

        cfg = load_scene_config(path)  # validates early, in the parent process
        return {"kind": "file", "name": cfg.name, "text": path.read_text()}
    from fluidmanip.scenes.families import get_family

    get_family(scene)
    return {"kind": "family", "name": scene}


def episode_config(source: dict, seed: int, index: int, spacing: float, frames: int | None):
    from fluidmanip.typed_config import from_dict
    import yaml

    if source["kind"] == "family":
        from fluidmanip.scenes.families import generate_config

        cfg = generate_config(source["name"], seed, index, spacing)
    else:
        from fluidmanip.scenes.scene_config import SceneConfig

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
    from fluidmanip.typed_config import from_dict
    from fluidmanip.groundtruth.solver import PBFSolver
    from fluidmanip.scenes.scene_config import build_scene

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
    bad = episode_format.first_nonfinite(positions)
    if bad is not None:
        raise NonFiniteError(f"episode {index} of scene '{cfg.name}': the ground truth turned non-finite at frame {bad}; "
                             "nothing of it was written (a motion too fast for the substeps? raise substeps in --solver-config)")
    objects = [episode_format.ObjectInfo(o.name, episode_format.mesh_key(o.mesh), o.kinematic, o.plane)
               for o in scene.objects]
    meshes = {episode_format.mesh_key(o.mesh): (o.vertices, o.faces) for o in scene.objects}
    meta = file_meta(source, seed, params, frames)
    meta["dt"] = cfg.dt
    require_space(part_path, positions.nbytes + scene.poses.nbytes + (1 << 20), "episode part")
    with atomic_file(part_path) as tmp, h5py.File(tmp, "w") as f:
        episode_format.write_root(f, meta)
        episode_format.write_episode(f, index, positions, scene.poses, objects, meshes,
                        {"seed": seed, "config": dump_yaml(cfg), "scene": cfg.name, "viscosity": run_params.xsph, "friction": run_params.friction,
                         "substeps": run_params.substeps, "speed_clamped": solver.clamped_total})
        f.flush()  # a full disk surfaces here, while the file's objects are open
    return {"index": index, "particles": len(scene.particles), "settle_s": t1 - t0,
            "ms_per_frame": 1000.0 * (t2 - t1) / max(scene.frames - 1, 1), "speed_clamped": solver.clamped_total}


def _solver_settings(stored: dict | None) -> dict | None:
    """A file's solver settings with the fields added to PBFParams since it was written at their defaults, which
    keep the solver as it was (through JSON, the form in which files store them)."""
    if stored is None:
        return None
    from fluidmanip.groundtruth.params import PBFParams

    return {**json.loads(json.dumps(to_dict(PBFParams()))), **stored}


def _same_settings(path: Path, meta: dict) -> None:
    with episode_format.EpisodeFile(path) as ef:
        have = ef.meta
    if (have.get("generator") != json.loads(json.dumps(meta["generator"]))
            or _solver_settings(have.get("solver")) != _solver_settings(json.loads(json.dumps(meta["solver"])))):
        raise DataError(f"{path} was generated with other settings (scene, seed, frames or solver); "
                        "use another --out or delete it")


def _stale(paths: list[Path], source: dict, seed: int, spacing: float, frames: int | None) -> list[int]:
    """Episodes in ``paths`` whose stored scene config is not what the source generates now (a changed family)."""
    import h5py
    import yaml

    from fluidmanip.scenes.scene_config import scene_config_from_dict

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
        with episode_format.EpisodeFile(out) as ef:
            done |= {int(n) for n in ef.names}
    if parts.is_dir():
        for p in sorted(parts.glob("episode_*.h5")):
            try:
                with episode_format.EpisodeFile(p) as ef:
                    names = ef.names
            except DataError:
                continue  # a corrupt part is simply redone
            _same_settings(p, meta)
            done |= {int(n) for n in names}
    return done


def _lock_holder(lock: Path) -> tuple[str, int] | None:
    """``(host, pid)`` written in a merge lock, or None when it cannot be read."""
    try:
        host, pid = lock.read_text().split()
        return host, int(pid)
    except (OSError, ValueError):
        return None


def _take_lock(lock: Path) -> str | None:
    """Create ``lock`` holding this host and pid; None when taken, else who holds it.

    A lock left by a dead process on this host (a merge killed or out of disk) is taken over; one of a
    live process, or of another host (which this host cannot check), is respected.
    """
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            holder = _lock_holder(lock)
            here = socket.gethostname()
            if holder is not None and holder[0] == here and not pid_alive(holder[1]) or \
                    holder is None and time.time() - _mtime(lock) > 60.0:
                # Its merger is gone (or it is an unreadable lock older than any lock write takes).
                lock.unlink(missing_ok=True)
                continue
            return f"pid {holder[1]} on {holder[0]}" if holder else "an unknown process"
        with os.fdopen(fd, "w") as f:
            f.write(f"{socket.gethostname()} {os.getpid()}\n")
        return None
    return "another process"


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return time.time()


def merge(out: Path, parts: Path, meta: dict) -> str | None:
    """Write ``out`` from its previous content plus every part, atomically; then drop the parts.

    Returns None when merged, or who holds the merge lock (another shard merging) when not. A merge that
    fails (a full disk) releases the lock and keeps the parts and the earlier ``out``.
    """
    lock = parts / ".merge-lock"
    holder = _take_lock(lock)
    if holder is not None:
        return holder
    try:
        sources = ([out] if out.exists() else []) + sorted(parts.glob("episode_*.h5"))
        remove_stale_temporaries(out)
        require_space(out, sum(p.stat().st_size for p in sources) + (1 << 20), "merged file")
        with atomic_file(out) as tmp, h5py.File(tmp, "w") as dst:
            episode_format.write_root(dst, meta)
            for src_path in sources:
                with episode_format.EpisodeFile(src_path) as ef:
                    if src_path != out:
                        dst.attrs["dt"] = ef.meta["dt"]
                    for key in ef.f["meshes"]:
                        if key not in dst["meshes"]:
                            ef.f.copy(ef.f["meshes"][key], dst["meshes"], name=key)
                    for name in ef.names:
                        if name not in dst["episodes"]:
                            ef.f.copy(ef.f["episodes"][name], dst["episodes"], name=name)
            dst.flush()  # a full disk surfaces here, while the file's objects are open
    except BaseException:
        lock.unlink(missing_ok=True)
        raise
    shutil.rmtree(parts, ignore_errors=True)
    return None


def _die_with_parent(parent: int) -> None:
    """Worker initializer: end this worker when the generating process dies, even by SIGKILL."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # 1 = PR_SET_PDEATHSIG
    if os.getppid() != parent:  # it died before the line above ran
        os._exit(1)

    def watch():  # elsewhere (and as a second line on Linux): poll for being orphaned
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


# Bytes per particle of an episode in flight beside its recorded positions: solver state, neighbour
# lists (max_neighbors int32), hash grid and the collision buffers.
_SOLVER_BYTES_PER_PARTICLE = 1024
# Bytes per candidate lattice site while seeding a fill (float64 sites, masks, the classification's copies).
_SEED_BYTES_PER_SITE = 96
# A worker process's own footprint (Python, Warp, the meshes), measured at ~370 MB.
_WORKER_BYTES = 400 * 2**20
# Ground-truth seconds per particle and substep: ~100 ms per frame for 1K particles x 4 substeps on one CPU
# core (rotation family; 450 ms on a loaded 2-core machine); a GPU is taken as a hundred times faster. For a
# refusal of runs that would take hours, not for planning.
_CPU_S_PER_PARTICLE_SUBSTEP = 25e-6
_GPU_S_PER_PARTICLE_SUBSTEP = 0.25e-6
# Particles per episode above which generate refuses unless the limit is raised (the families hold 1K-16K).
MAX_PARTICLES = 500_000


def available_memory() -> int:
    """Bytes of memory available for new work (MemAvailable on Linux, physical memory elsewhere)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 1 << 40


def check_scene(cfg, where: str) -> None:
    """Refuse a scene config whose request cannot be honoured: non-positive or non-finite frame time, counts,
    scales or boxes, and NaN anywhere in the numbers (infinity only as a no-slip ``wall_friction``)."""
    def finite(x) -> bool:
        return bool(np.isfinite(np.asarray(x, dtype=np.float64)).all())

    if not (math.isfinite(cfg.dt) and cfg.dt > 0):
        raise ConfigError(f"{where}: dt must be a positive number of seconds per frame, got {cfg.dt}")
    if cfg.frames < 1:
        raise ConfigError(f"{where}: frames must be at least 1, got {cfg.frames}")
    if cfg.settle_frames < 0:
        raise ConfigError(f"{where}: settle_frames must be at least 0, got {cfg.settle_frames}")
    if cfg.viscosity is not None and not (math.isfinite(cfg.viscosity) and cfg.viscosity >= 0):
        raise ConfigError(f"{where}: viscosity must be a finite number >= 0, got {cfg.viscosity}")
    if cfg.wall_friction is not None and not cfg.wall_friction >= 0:
        raise ConfigError(f"{where}: wall_friction must be >= 0 (.inf for no-slip), got {cfg.wall_friction}")
    for o in cfg.objects:
        if not (math.isfinite(o.scale) and o.scale > 0):
            raise ConfigError(f"{where}: object {o.name!r}: scale must be a positive number, got {o.scale}")
        if not (finite(o.position) and finite(o.rotation)):
            raise ConfigError(f"{where}: object {o.name!r}: position and rotation must be finite numbers")
        if o.thin_shell is not None and not (math.isfinite(o.thin_shell) and o.thin_shell > 0):
            raise ConfigError(f"{where}: object {o.name!r}: thin_shell must be a positive thickness (m), got {o.thin_shell}")
    for k, fill in enumerate(cfg.liquid):
        if fill.particles < 1:
            raise ConfigError(f"{where}: liquid[{k}] asks for {fill.particles} particles; ask for at least 1")
        if fill.box is not None and not (finite(fill.box) and all(a < b for a, b in zip(*fill.box))):
            raise ConfigError(f"{where}: liquid[{k}].box must be finite with its min corner below its max corner")


def plan(source: dict, seed: int, params: PBFParams, frames: int | None) -> dict:
    """Check episode 0's scene (and so the scene source) before any worker starts, and estimate one episode:
    its particle count, frames and the peak bytes of a worker simulating it.

    Motions are evaluated (non-finite poses are refused) and every fill's candidate lattice counted from its
    container's bounding box, so a mesh in the wrong units is caught before seeding allocates for it.
    """
    from fluidmanip.scenes.scene_config import initial_pose, resolve_mesh
    from fluidmanip.scenes.motions import make_motion

    cfg = episode_config(source, seed, 0, params.spacing, frames)
    where = f"scene '{cfg.name}'"
    check_scene(cfg, where)
    boxes = {}
    for o in cfg.objects:
        if o.motion is not None and o.kinematic:
            poses = make_motion(o.motion, initial_pose(o), cfg.frames, cfg.dt)
            bad = episode_format.first_nonfinite(poses)
            if bad is not None:
                raise ConfigError(f"{where}: the motion of object {o.name!r} gives a non-finite pose at frame {bad} "
                                  "(NaN or inf among its parameters?)")
        if any(f.container == o.name for f in cfg.liquid):
            from fluidmanip.geometry import pose

            v = pose.apply(initial_pose(o), np.asarray(resolve_mesh(o.mesh, o.scale, o.thin_shell).vertices, np.float64))
            boxes[o.name] = (v.min(0), v.max(0))
    sites = 0
    for fill in cfg.liquid:
        lo, hi = (np.asarray(fill.box[0], float), np.asarray(fill.box[1], float)) if fill.container is None \
            else boxes.get(fill.container, (np.zeros(3), np.zeros(3)))
        n = float(np.prod(np.floor((hi - lo) / params.spacing) + 1))
        sites = max(sites, n)
        if fill.container is not None and n * _SEED_BYTES_PER_SITE > available_memory():
            size = " x ".join(f"{x:.3g}" for x in hi - lo)
            raise ResourceError(f"{where}: seeding container {fill.container!r} would test {n:.3g} lattice sites (its "
                                f"bounding box is {size} m at spacing {params.spacing} m): is its mesh in millimetres? "
                                "give the object `scale: 0.001`")
    particles = sum(f.particles for f in cfg.liquid)
    episode = max(cfg.frames * particles * 3 * 4 + particles * _SOLVER_BYTES_PER_PARTICLE, int(sites) * _SEED_BYTES_PER_SITE)
    return {"particles": particles, "frames": cfg.frames, "worker_bytes": episode + _WORKER_BYTES,
            "file_bytes": cfg.frames * particles * 3 * 4}


def generate(scene: str, episodes: int, seed: int, out: str | Path, device: str = "cpu", workers: int = 1,
             shard: tuple[int, int] = (0, 1), params: PBFParams | None = None, frames: int | None = None,
             progress: bool = True, force: bool = False, max_particles: int = MAX_PARTICLES) -> dict:
    """Generate ``episodes`` episodes of ``scene`` (family name or YAML path) into ``out``.

    Returns a summary: episodes simulated now, skipped, whether ``out`` holds every episode (``complete``),
    who holds the merge lock when another process merges (``merging``), mean ms/frame. Before any worker
    starts, the scene is checked (:func:`check_scene`, :func:`plan`) and a run is refused with
    :class:`ResourceError` whose episodes hold more than ``max_particles``, or (unless ``force``) whose workers
    would need more memory than is available or that would take more than about an hour. Workers die with this
    process, even when it is killed with SIGKILL.
    """
    params = params or PBFParams()
    out = Path(out)
    if episodes < 1:
        raise DataError("--episodes must be at least 1")
    if workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {workers}")
    if frames is not None and frames < 1:
        raise ConfigError(f"--frames must be at least 1, got {frames}")
    k, n = shard
    if not 0 <= k < n:
        raise DataError(f"--shard {k}/{n} is invalid: use i/n with 0 <= i < n")
    if out.is_dir():
        raise DataError(f"--out {out} is a folder; give a file name such as {out / 'episodes.h5'}")
    source = scene_source(scene)
    estimate = plan(source, seed, params, frames)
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
    parallel = max(1, min(workers, len(todo)))
    need = parallel * estimate["worker_bytes"]
    if todo and estimate["particles"] > max_particles:
        raise ResourceError(f"{source['name']}: an episode would hold {estimate['particles']} particles at spacing "
                            f"{params.spacing} m, above the limit of {max_particles}; raise --spacing, or raise the "
                            "limit with --max-particles")
    if todo and need > available_memory() and not force:
        raise ResourceError(f"{source['name']}: {estimate['particles']} particles x {estimate['frames']} frames need about "
                            f"{need / 2**30:.1f} GiB with {parallel} worker(s), but {available_memory() / 2**30:.1f} GiB "
                            "are available; raise --spacing, lower --workers or --frames, or pass --force to try anyway")
    hours = len(todo) * estimate["frames"] * estimate["particles"] * params.for_particle_count(estimate["particles"]).substeps \
        * (_GPU_S_PER_PARTICLE_SUBSTEP if device.startswith("cuda") else _CPU_S_PER_PARTICLE_SUBSTEP) / parallel / 3600
    if todo and hours > 1.0 and not force:
        raise ResourceError(f"{source['name']}: {len(todo)} episode(s) of {estimate['particles']} particles x "
                            f"{estimate['frames']} frames would take roughly {hours:.0f} hours on {device} with {parallel} "
                            "worker(s); raise --spacing, generate fewer --episodes per run, or pass --force to start")
    parts.mkdir(exist_ok=True)
    remove_stale_temporaries(out)
    for i in todo:
        remove_stale_temporaries(parts / f"episode_{i:05d}.h5")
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
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=_die_with_parent,
                                 initargs=(os.getpid(),)) as pool:
            futures = [pool.submit(simulate_episode, *a) for a in args]
            try:
                for fut in as_completed(futures):
                    stats.append(fut.result())
                    bar and bar.update()
            except BaseException:
                # Episodes not begun are dropped; those in flight finish and keep their parts.
                pool.shutdown(wait=True, cancel_futures=True)
                raise
    if bar:
        bar.close()
    present = _present(out, parts, meta)
    all_present = all(i in present for i in range(episodes))
    merging = None
    if all_present and any(parts.glob("episode_*.h5")):
        merging = merge(out, parts, meta)
    elif all_present:
        shutil.rmtree(parts, ignore_errors=True)
    # Complete means OUT itself holds every episode, not that parts of them lie about.
    with episode_format.EpisodeFile(out) if out.exists() else contextlib.nullcontext() as ef:
        written = {int(x) for x in ef.names} if ef is not None else set()
    complete = all(i in written for i in range(episodes))
    return {
        "out": str(out),
        "simulated": len(stats),
        "skipped": len([i for i in range(episodes) if i % n == k]) - len(todo),
        "complete": complete,
        **({"merging": merging} if merging else {}),
        "missing": sorted(set(range(episodes)) - present),
        "ms_per_frame": float(np.mean([s["ms_per_frame"] for s in stats])) if stats else None,
        "particles": sorted({s["particles"] for s in stats}),
        # Particle-substeps whose speed the ground truth clamped to max_speed (0 unless something exploded).
        "speed_clamped": int(sum(s["speed_clamped"] for s in stats)),
    }
