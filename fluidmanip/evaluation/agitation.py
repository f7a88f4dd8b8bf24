"""Agitation: how fast a liquid moves relative to the container that holds it.

A liquid resting in a jug, or carried by it, has almost no motion in the jug's body frame: the ground truth's
settled liquid moves about 0.15-0.3 mm per frame there (its jitter), whatever the jug does. A learned simulator
that injects energy makes its liquid churn inside a still jug, which no Chamfer number at one frame shows until
the liquid spills. :func:`agitation` is the per-frame RMS displacement of the particles in the container's body
frame; :func:`agitation_file` compares it for the prediction and the ground truth of a rollout file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fluidmanip.geometry import pose as pose_math


def agitation(positions: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Per-frame RMS displacement ``[T - 1]`` (m / frame) of particles ``positions`` ``[T, N, 3]`` (world) in the
    body frame of the container posed by ``poses`` ``[T, 7]``: 0 for liquid that moves rigidly with it."""
    x = np.asarray(positions, dtype=np.float64)
    local = pose_math.apply_inverse(np.asarray(poses, dtype=np.float64)[:, None, :], x)  # [T, N, 3] body frame
    return np.sqrt((np.diff(local, axis=0) ** 2).sum(-1).mean(-1))


def agitation_file(path: str | Path, frames: tuple[int, ...] = (30, 60, 120, 240)) -> dict:
    """Agitation of every episode of a rollout file (``predicted`` beside the ground truth ``positions``) in the
    body frame of its first kinematic object, in mm / frame: both curves' values at ``frames`` (the step into
    that frame, averaged over 5 frames around it), their means over all predicted frames, and the ratio of the
    means (1 for a model that churns as much as the ground truth). Only complete episodes count; a file that
    is not a rollout file, or has nothing to score, raises DataError."""
    from fluidmanip.data import episodes as episode_format
    from fluidmanip.graph.build import HISTORY
    from fluidmanip.rollout import check_rollout_file, open_rollouts

    check_rollout_file(path)
    out = {}
    with open_rollouts(path) as f:
        for name in episode_format.complete_episodes(f):
            g = f["episodes"][name]
            kin = [k for k, v in enumerate(g.attrs["object_kinematic"]) if bool(v)]
            if not kin:
                continue
            poses = g["poses"][()][:, kin[0]]
            truth = 1000.0 * agitation(g["positions"][()], poses)
            pred = 1000.0 * agitation(g["predicted"][()], poses)
            at = lambda c, t: float(c[max(t - 3, 0):t + 2].mean())  # noqa: E731  (frame t: step t-1 -> t)
            later = slice(HISTORY, None)  # steps into predicted frames
            row = {"truth": {t: at(truth, t) for t in frames if t <= len(truth)},
                   "predicted": {t: at(pred, t) for t in frames if t <= len(pred)},
                   "truth_mean": float(truth[later].mean()), "predicted_mean": float(pred[later].mean())}
            row["ratio"] = row["predicted_mean"] / max(row["truth_mean"], 1e-12)
            out[name] = row
    return out
