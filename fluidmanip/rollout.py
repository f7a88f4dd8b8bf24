"""Rollouts of the learned simulator on recorded episodes, written to files for evaluation and viz.

A rollout starts from the ground truth's first H + 1 frames (the velocity history the model needs)
and then feeds the model its own predictions, with the objects' recorded poses as controls.

Rollout files share the episode schema (:mod:`fluidmanip.data.episodes`) with
``format = "fluidmanip.rollouts"``; each episode group also holds ``predicted`` ``[T, N, 3]``
float32 and the attributes ``model``, ``checkpoint``, ``ms_per_step``, ``teacher_forced`` and ``kind``
(a :class:`PredictorKind` value; files without it hold learned rollouts). ``positions`` is the reference
the prediction is scored against: the recorded ground truth, except in chaos-floor files
(:mod:`fluidmanip.trivial.chaos`), where it is the ground truth rerun from the recorded frame 0.

Any :class:`fluidmanip.state.EpisodeSimulator` rolls out here: the learned simulator and the trivial
predictors (:mod:`fluidmanip.trivial.predictors`) get the same copied frames and the same controls.
"""

from __future__ import annotations

import time
from enum import Enum
from pathlib import Path

import h5py
import numpy as np
import torch

from fluidmanip.atomic import atomic_file
from fluidmanip.data import episodes as E
from fluidmanip.graph.build import HISTORY
from fluidmanip.state import EpisodeSimulator

ROLLOUT_FORMAT = "fluidmanip.rollouts"


class PredictorKind(str, Enum):
    """What made a rollout's predictions, and so how its numbers are read."""

    LEARNED = "learned"  # a trained network
    TRIVIAL = "trivial"  # a predictor with nothing learned: every learned model must beat it
    FLOOR = "floor"  # the ground truth against itself (chaos floor): no model can be expected to get below it


def predictor_kind(attrs) -> PredictorKind:
    """The kind recorded in a rollout episode's attributes (learned when absent, as in older files)."""
    value = attrs.get("kind", PredictorKind.LEARNED.value)
    return PredictorKind(value.decode() if isinstance(value, bytes) else str(value))


def simulate_scene(sim, scene, frames: int | None = None) -> np.ndarray:
    """Positions ``[T, N, 3]`` of ``scene`` under any simulator of the contract (ground truth or learned):
    ``init(scene)``, then ``step`` with each next frame's poses as controls."""
    frames = min(frames or scene.frames, scene.frames)
    state = sim.init(scene)
    out = np.empty((frames, len(scene.particles), 3), dtype=np.float32)
    out[0] = np.asarray(torch.as_tensor(state.positions).detach().cpu())
    for t in range(1, frames):
        state = sim.step(state, scene.poses[t])
        out[t] = np.asarray(torch.as_tensor(state.positions).detach().cpu())
    return out


@torch.no_grad()
def rollout(sim: EpisodeSimulator, positions: np.ndarray, poses: np.ndarray, frames: int | None = None,
            progress: bool = False) -> tuple[np.ndarray, float]:
    """Predicted positions ``[T, N, 3]`` (the first H + 1 frames copied from ``positions``) and ms per step.

    ``sim`` must already hold the episode's meshes (``sim.set_meshes``).
    """
    frames = min(frames or len(positions), len(positions))
    hist = torch.as_tensor(positions[:HISTORY + 1], dtype=torch.float32, device=sim.device)
    state = sim.init_from(hist, torch.as_tensor(poses[1:HISTORY + 1], dtype=torch.float32, device=sim.device), HISTORY)
    out = np.empty((frames,) + positions.shape[1:], dtype=np.float32)
    out[:HISTORY + 1] = positions[:HISTORY + 1]
    steps = range(HISTORY + 1, frames)
    if progress:
        from tqdm import tqdm

        steps = tqdm(steps, desc="rollout", unit="step", leave=False)
    t0 = time.perf_counter()
    for t in steps:
        state = sim.step(state, poses[t])
        out[t] = state.positions.cpu().numpy()
    if sim.device.type == "cuda":
        torch.cuda.synchronize()
    ms = 1000.0 * (time.perf_counter() - t0) / max(frames - HISTORY - 1, 1)
    return out, ms


def one_step(sim: EpisodeSimulator, positions: np.ndarray, poses: np.ndarray, frames: int | None = None) -> np.ndarray:
    """Teacher-forced predictions ``[T, N, 3]``: frame t is one learned step from the true frames t-H-1 .. t-1
    (the first H + 1 frames copied). What a single step does to a true state, free of rollout drift.

    ``sim`` must already hold the episode's meshes.
    """
    frames = min(frames or len(positions), len(positions))
    out = np.empty((frames,) + positions.shape[1:], dtype=np.float32)
    out[:HISTORY + 1] = positions[:HISTORY + 1]
    with torch.no_grad():
        for t in range(HISTORY + 1, frames):
            hist = torch.as_tensor(positions[t - HISTORY - 1:t], dtype=sim.dtype, device=sim.device)
            state = sim.init_from(hist, torch.as_tensor(poses[t - HISTORY:t], dtype=sim.dtype, device=sim.device), t - 1)
            out[t] = sim.step(state, poses[t]).positions.cpu().numpy()
    return out


def rollout_file(sim: EpisodeSimulator, data: str | Path, out: str | Path, checkpoint: str = "", model_name: str = "",
                 episodes: list[int] | None = None, frames: int | None = None, progress: bool = True,
                 teacher_forced: bool = False, kind: PredictorKind = PredictorKind.LEARNED) -> Path:
    """Roll ``sim`` out on episodes of ``data`` and write ground truth + predictions to ``out`` atomically.

    ``teacher_forced``: write one-step predictions from the true states (:func:`one_step`) instead of a rollout.
    ``kind``: what ``sim`` is (stored with every episode).
    """
    with atomic_file(out) as tmp:
        with E.EpisodeFile(data) as ef, h5py.File(tmp, "w") as f:
            meta = ef.meta
            E.write_root(f, {**meta, "gravity": np.asarray(meta["gravity"])})
            f.attrs["format"] = ROLLOUT_FORMAT
            f.attrs["source"] = str(data)
            names = ef.names if episodes is None else [ef.names[i] for i in episodes if i < len(ef.names)]
            bar = None
            if progress:
                from tqdm import tqdm

                bar = tqdm(names, desc=f"rollout {Path(data).name}", unit="episode")
            for name in bar or names:
                ep = ef.load(name)
                sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects],
                               [o.plane for o in ep.objects])
                if teacher_forced:
                    pred, ms = one_step(sim, ep.positions, ep.poses, frames), float("nan")
                else:
                    pred, ms = rollout(sim, ep.positions, ep.poses, frames)
                n = len(pred)
                E.write_episode(f, int(name), ep.positions[:n], ep.poses[:n], list(ep.objects), ep.meshes,
                                {k: v for k, v in ep.attrs.items() if k in ("seed", "config", "scene")})
                g = f["episodes"][name]
                g.create_dataset("predicted", data=pred, compression="gzip", compression_opts=1, shuffle=True)
                g.attrs["model"] = model_name
                g.attrs["checkpoint"] = checkpoint
                g.attrs["ms_per_step"] = ms
                g.attrs["teacher_forced"] = teacher_forced
                g.attrs["kind"] = PredictorKind(kind).value
    return Path(out)


def open_rollouts(path: str | Path) -> h5py.File:
    """Open a rollout file (clear errors for other files)."""
    return E.open_file(path, ROLLOUT_FORMAT, "rollout", "fluidmanip rollout")
