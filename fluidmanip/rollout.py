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

import os
import time
from enum import Enum
from pathlib import Path

import h5py
import numpy as np
import torch

from fluidmanip.atomic import atomic_file, remove_stale_temporaries, require_space
from fluidmanip.data import episodes as episode_format
from fluidmanip.errors import ConfigError, DataError, NonFiniteError
from fluidmanip.graph.build import HISTORY
from fluidmanip.state import EpisodeSimulator, simulate_frames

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
    """Positions ``[T, N, 3]`` of ``scene`` under any simulator of the contract (:func:`fluidmanip.state.simulate_frames`)."""
    return simulate_frames(sim, scene, frames)


@torch.no_grad()
def rollout(sim: EpisodeSimulator, positions: np.ndarray, poses: np.ndarray, frames: int | None = None,
            progress: bool = False, stop_nonfinite: bool = False) -> tuple[np.ndarray, float]:
    """Predicted positions ``[T, N, 3]`` (the first H + 1 frames copied from ``positions``) and ms per step.

    ``sim`` must already hold the episode's meshes (``sim.set_meshes``). ``frames`` (at least 1; None: all)
    caps the length at the episode's. ``stop_nonfinite``: a prediction that turns NaN or inf raises
    :class:`NonFiniteError` naming the frame and how many particles, rather than carrying on with it (off:
    the NaN stay in the result, as a training run's validation metric wants them).
    """
    frames = _frames(frames, len(positions))
    hist = torch.as_tensor(positions[:HISTORY + 1], dtype=torch.float32, device=sim.device)
    state = sim.init_from(hist, torch.as_tensor(poses[1:HISTORY + 1], dtype=torch.float32, device=sim.device), HISTORY)
    out = np.empty((frames,) + positions.shape[1:], dtype=np.float32)
    out[:HISTORY + 1] = positions[:min(frames, HISTORY + 1)]  # frames <= H + 1: the first frames, copied
    steps = range(HISTORY + 1, frames)
    if progress:
        from tqdm import tqdm

        steps = tqdm(steps, desc="rollout", unit="step", leave=False)
    t0 = time.perf_counter()
    for t in steps:
        state = sim.step(state, poses[t])
        out[t] = state.positions.cpu().numpy()
        if stop_nonfinite:
            _check_finite(out[t], t)
    if sim.device.type == "cuda":
        torch.cuda.synchronize()
    ms = 1000.0 * (time.perf_counter() - t0) / max(frames - HISTORY - 1, 1)
    return out, ms


def one_step(sim: EpisodeSimulator, positions: np.ndarray, poses: np.ndarray, frames: int | None = None,
             stop_nonfinite: bool = False) -> np.ndarray:
    """Teacher-forced predictions ``[T, N, 3]``: frame t is one learned step from the true frames t-H-1 .. t-1
    (the first H + 1 frames copied). What a single step does to a true state, free of rollout drift.

    ``sim`` must already hold the episode's meshes.
    """
    frames = _frames(frames, len(positions))
    out = np.empty((frames,) + positions.shape[1:], dtype=np.float32)
    out[:HISTORY + 1] = positions[:min(frames, HISTORY + 1)]  # frames <= H + 1: the first frames, copied
    with torch.no_grad():
        for t in range(HISTORY + 1, frames):
            hist = torch.as_tensor(positions[t - HISTORY - 1:t], dtype=sim.dtype, device=sim.device)
            state = sim.init_from(hist, torch.as_tensor(poses[t - HISTORY:t], dtype=sim.dtype, device=sim.device), t - 1)
            out[t] = sim.step(state, poses[t]).positions.cpu().numpy()
            if stop_nonfinite:
                _check_finite(out[t], t)
    return out


def _frames(frames: int | None, available: int) -> int:
    if frames is None:
        return available
    if frames < 1:
        raise ConfigError(f"frames must be at least 1, got {frames}")
    return min(frames, available)


def _check_finite(x: np.ndarray, t: int) -> None:
    bad = ~np.isfinite(x).all(axis=-1)
    if bad.any():
        raise NonFiniteError(f"the prediction became non-finite at frame {t}: {int(bad.sum())} of {len(x)} particles "
                             "are NaN or inf; nothing was written (the model diverged: try --project-crossings, "
                             "fewer --frames or another checkpoint)")


def _is_rollout_file(path: Path) -> bool:
    try:
        with h5py.File(path, "r") as f:
            return episode_format.attr_text(f.attrs.get("format", "")) == ROLLOUT_FORMAT
    except OSError:
        return False


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether paths ``a`` and ``b`` name one file (through links too)."""
    a, b = Path(a), Path(b)
    if a.exists() and b.exists():
        return os.path.samefile(a, b)
    return a.resolve() == b.resolve()


def check_output(out: str | Path, data: str | Path, checkpoint: str | Path | None = None) -> None:
    """Refuse an ``out`` that would destroy an input: the data file, the checkpoint, or any existing file
    that is not a rollout file (a rollout file is replaced, as rerunning a rollout should)."""
    out = Path(out)
    for what, other in (("--data", data), ("--checkpoint", checkpoint)):
        if other and same_file(out, other):
            raise DataError(f"--out {out} is the {what} file; writing there would destroy it: choose another --out")
    if out.is_dir():
        raise DataError(f"--out {out} is a folder; give a file name such as {out / 'rollouts.h5'}")
    if out.exists() and not _is_rollout_file(out):
        raise DataError(f"--out {out} exists and is not a rollout file; rollout replaces only its own outputs: "
                        "choose another --out or remove it")


def rollout_file(sim: EpisodeSimulator, data: str | Path, out: str | Path, checkpoint: str = "", model_name: str = "",
                 episodes: list[int] | None = None, frames: int | None = None, progress: bool = True,
                 teacher_forced: bool = False, kind: PredictorKind = PredictorKind.LEARNED,
                 stop_nonfinite: bool = False) -> Path:
    """Roll ``sim`` out on episodes of ``data`` and write ground truth + predictions to ``out`` atomically.

    ``teacher_forced``: write one-step predictions from the true states (:func:`one_step`) instead of a rollout.
    ``kind``: what ``sim`` is (stored with every episode). ``episodes``: positions in the file, each in range.
    ``stop_nonfinite``: a prediction that turns NaN or inf raises :class:`NonFiniteError` and nothing is written
    (off: it is written as it is, for a suite's tables to show as nan).

    Raises :class:`DataError` before anything is written when ``out`` would replace ``data``, ``checkpoint`` or a
    file that is not a rollout file, when an episode position is out of range or ``data`` holds no complete
    episode, or when the disk cannot hold the result; a prediction that turns non-finite leaves ``out`` untouched.
    """
    check_output(out, data, checkpoint or None)
    with episode_format.EpisodeFile(data) as ef:
        names = _selected(ef, episodes)
        for n in names:
            episode_format.check_layout(ef.f, n, ef.path)
        size = sum(2 * ef.f["episodes"][n]["positions"].size * 4 + ef.f["episodes"][n]["poses"].size * 8 for n in names)
    remove_stale_temporaries(out)
    require_space(out, size + (1 << 20), "rollout file")
    with atomic_file(out) as tmp:
        with episode_format.EpisodeFile(data) as ef, h5py.File(tmp, "w") as f:
            meta = ef.meta
            episode_format.write_root(f, {**meta, "gravity": np.asarray(meta["gravity"])})
            f.attrs["format"] = ROLLOUT_FORMAT
            f.attrs["source"] = str(data)
            bar = None
            if progress:
                from tqdm import tqdm

                bar = tqdm(names, desc=f"rollout {Path(data).name}", unit="episode")
            for name in bar or names:
                ep = ef.load(name)
                sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects],
                               [o.plane for o in ep.objects])
                if teacher_forced:
                    pred, ms = one_step(sim, ep.positions, ep.poses, frames, stop_nonfinite), float("nan")
                else:
                    pred, ms = rollout(sim, ep.positions, ep.poses, frames, stop_nonfinite=stop_nonfinite)
                n = len(pred)
                episode_format.write_episode(f, int(name), ep.positions[:n], ep.poses[:n], list(ep.objects), ep.meshes,
                                {k: v for k, v in ep.attrs.items() if k in ("seed", "config", "scene")})
                g = f["episodes"][name]
                g.create_dataset("predicted", data=pred, compression="gzip", compression_opts=1, shuffle=True)
                g.attrs["model"] = model_name
                g.attrs["checkpoint"] = checkpoint
                g.attrs["ms_per_step"] = ms
                g.attrs["teacher_forced"] = teacher_forced
                g.attrs["kind"] = PredictorKind(kind).value
            # A full disk surfaces here as an exception, while every HDF5 object is still open.
            f.flush()
    return Path(out)


def _selected(ef: episode_format.EpisodeFile, episodes: list[int] | None) -> list[str]:
    if not ef.names:
        raise DataError(f"{ef.path} holds no complete episode; nothing to roll out")
    if episodes is None:
        return list(ef.names)
    if not episodes:
        raise ConfigError("--episodes lists no episode; leave it out to roll out all")
    bad = [i for i in episodes if not 0 <= i < len(ef.names)]
    if bad:
        raise DataError(f"{ef.path} has {len(ef.names)} complete episode(s); episode position(s) "
                        f"{', '.join(map(str, bad))} are out of range (use 0 .. {len(ef.names) - 1})")
    return [ef.names[i] for i in episodes]


def open_rollouts(path: str | Path) -> h5py.File:
    """Open a rollout file (clear errors for other files)."""
    return episode_format.open_file(path, ROLLOUT_FORMAT, "rollout", "fluidmanip rollout")


def check_rollout_file(path: str | Path) -> None:
    """Refuse a rollout file that cannot be scored: not a rollout file, no complete episode, an episode without
    ``predicted`` or with prediction and truth of other shapes, too short to hold a predicted frame, or non-finite."""
    with open_rollouts(path) as f:
        names = episode_format.complete_episodes(f)
        if not names:
            raise DataError(f"{path} holds no complete episode; nothing to evaluate")
        for name in names:
            g = f["episodes"][name]
            if "predicted" not in g or "positions" not in g or "poses" not in g:
                raise DataError(f"{path}: episode {name} lacks positions, poses or predicted; write it again with "
                                "`fluidmanip rollout`")
            pred, true = g["predicted"], g["positions"]
            if pred.shape != true.shape or pred.ndim != 3:
                raise DataError(f"{path}: episode {name} predicts {pred.shape} but records {true.shape}")
            if pred.shape[0] < HISTORY + 2:
                raise DataError(f"{path}: episode {name} has {pred.shape[0]} frames, none predicted (the first "
                                f"{HISTORY + 1} are copied); roll out at least {HISTORY + 2}")
            for what, ds in (("predicted", pred), ("positions", true), ("poses", g["poses"])):
                bad = episode_format.first_nonfinite(ds[()])
                if bad is not None:
                    raise DataError(f"{path}: episode {name} has non-finite {what} (first at frame {bad})")
