"""The chaos floor: how far the ground truth drifts from itself when frame 0 moves by a hair.

Liquid is chaotic: two runs of the same solver whose starts differ by far less than a particle spacing part
ways. No learned model can be expected to follow one run more closely than a second run follows it, so the
distance between the two is a floor under every learned number.

Per episode of an episode file, the PBF ground truth reruns the recorded object poses twice from the recorded
frame 0, at rest and without settling (the recorded run's frame-0 velocities are not stored):

* the reference: frame 0 as recorded;
* the perturbed run: frame 0 plus Gaussian noise of ``noise`` x spacing per coordinate (default 1 %),
  drawn from ``(seed, episode)``.

Both go into a rollout file (:mod:`fluidmanip.rollout` schema) as ``positions`` (the reference) and
``predicted`` (the perturbed run), with ``kind = floor``, so every metric of :mod:`fluidmanip.evaluation`
reads it as it reads a model's rollout, over the same frames. With ``noise = 0`` the two runs are the same
computation and the floor is exactly zero on the CPU (the Warp CPU kernels run serially; on CUDA float
atomics can reorder sums). The episode attributes ``noise`` (fraction of the spacing) and
``rerun_vs_recorded_mm`` (the mean Chamfer distance of the reference to the recorded run over the same frames:
the cost of the at-rest restart) record how it was made.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import yaml

from fluidmanip.atomic import atomic_file
from fluidmanip.typed_config import from_dict
from fluidmanip.data import episodes as episode_format
from fluidmanip.data.generate import episode_params
from fluidmanip.evaluation.metrics import chamfer_curve
from fluidmanip.graph.build import HISTORY
from fluidmanip.groundtruth.params import PBFParams
from fluidmanip.groundtruth.solver import simulate
from fluidmanip.rollout import ROLLOUT_FORMAT, PredictorKind
from fluidmanip.scenes.scene_config import SceneConfig
from fluidmanip.scenes.scene import ObjectType, Scene, SceneObject

NOISE = 0.01  # perturbation of frame 0, standard deviation per coordinate as a fraction of the particle spacing
NAME = "chaos_floor"


def episode_scene(ep: episode_format.Episode, dt: float, start: np.ndarray, frames: int) -> Scene:
    """The recorded episode ``ep`` as a scene starting from particles ``start`` ``[N, 3]`` at rest (no settling),
    with its recorded poses (first ``frames``) and meshes."""
    objects = tuple(SceneObject(o.name, o.mesh, *ep.meshes[o.mesh], ObjectType.KINEMATIC if o.kinematic else ObjectType.STATIONARY,
                                o.plane) for o in ep.objects)
    return Scene(str(ep.attrs.get("scene", "")), objects, np.asarray(ep.poses[:frames], np.float64),
                 np.asarray(start, np.float32), dt, settle_frames=0)


def perturbed_start(x0: np.ndarray, spacing: float, noise: float, seed: int, episode: int) -> np.ndarray:
    """``x0`` ``[N, 3]`` plus Gaussian noise of standard deviation ``noise * spacing`` (m), drawn from ``(seed, episode)``."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, episode]))
    return (np.asarray(x0, np.float64) + rng.normal(0.0, noise * spacing, np.shape(x0))).astype(np.float32)


def solver_params(meta: dict, ep: episode_format.Episode) -> PBFParams:
    """The settings the episode was generated with: the file's solver, its particle count, its scene's overrides."""
    params = from_dict(PBFParams, meta["solver"])
    cfg = from_dict(SceneConfig, yaml.safe_load(ep.attrs["config"]))
    return episode_params(params, cfg, ep.positions.shape[1])


def rerun_pair(ep: episode_format.Episode, meta: dict, frames: int, noise: float = NOISE, seed: int = 0,
               device: str = "cpu") -> tuple[np.ndarray, np.ndarray]:
    """``(reference, perturbed)`` positions ``[frames, N, 3]`` of episode ``ep`` (see the module doc)."""
    params = solver_params(meta, ep)
    dt = float(meta["dt"])
    x0 = ep.positions[0]
    reference = simulate(episode_scene(ep, dt, x0, frames), params, device)
    start = perturbed_start(x0, float(meta["spacing"]), noise, seed, int(ep.attrs.get("episode", 0)))
    perturbed = simulate(episode_scene(ep, dt, start, frames), params, device)
    return reference, perturbed


def chaos_file(data: str | Path, out: str | Path, frames: int | None = None, episodes: list[int] | None = None,
               noise: float = NOISE, seed: int = 0, device: str = "cpu") -> Path:
    """Write the chaos-floor rollout file ``out`` for episodes of ``data`` (indices ``episodes``, the first
    ``frames`` frames), atomically."""
    with atomic_file(out) as tmp, episode_format.EpisodeFile(data) as ef, h5py.File(tmp, "w") as f:
        meta = ef.meta
        episode_format.write_root(f, {**meta, "gravity": np.asarray(meta["gravity"])})
        f.attrs["format"] = ROLLOUT_FORMAT
        f.attrs["source"] = str(data)
        names = ef.names if episodes is None else [ef.names[i] for i in episodes if i < len(ef.names)]
        for name in names:
            ep = ef.load(name)
            n = min(frames or len(ep.positions), len(ep.positions))
            reference, perturbed = rerun_pair(ep, meta, n, noise, seed, device)
            episode_format.write_episode(f, int(name), reference, ep.poses[:n], list(ep.objects), ep.meshes,
                            {k: v for k, v in ep.attrs.items() if k in ("seed", "config", "scene")})
            g = f["episodes"][name]
            g.create_dataset("predicted", data=perturbed, compression="gzip", compression_opts=1, shuffle=True)
            g.attrs["model"] = NAME
            g.attrs["checkpoint"] = ""
            g.attrs["ms_per_step"] = float("nan")
            g.attrs["teacher_forced"] = False
            g.attrs["kind"] = PredictorKind.FLOOR.value
            g.attrs["noise"] = noise
            drift = chamfer_curve(reference[HISTORY + 1:], ep.positions[HISTORY + 1:n])
            g.attrs["rerun_vs_recorded_mm"] = float(drift.mean() * 1e3) if len(drift) else float("nan")
    return Path(out)
