"""Checkpoint selection by a pour screen: every few hundred steps the trainer rolls the raw network out over the
first frames of a few held-out episodes and keeps the weights that come closest to the truth as ``best.pt``.

Why: one-step validation error does not rank rollouts (round 18 of results/recipe/: checkpoints of one run swing
by 3.5-7.1 mm of rollout Chamfer while their one-step error barely moves), so the last checkpoint of a run is a
draw; the screen is the measure the recipe is judged by, on episodes that are neither trained on nor tested on.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fluidmanip.errors import ConfigError, DataError

CONTAINER = "jug"  # the pouring object, whose poured fraction the screen also reports where an episode has one


@dataclass(frozen=True)
class ScreenEpisode:
    """One held-out episode's start, as the screen rolls it out.

    Attributes:
        name: ``FILE:EPISODE`` (file stem and the episode's name in it).
        positions: ``[T, N, 3]`` float32 true positions (world, m), the first ``frames`` frames.
        poses: ``[T, Q, 7]`` object poses of those frames.
        meshes: ``(vertices, faces)`` per object (body frame).
        kinematic: ``[Q]`` per object, whether it is driven.
        planes: ``[Q]`` per object, whether it is a floor plane.
        container: index of the pouring object, or None where the episode has none.
    """

    name: str
    positions: np.ndarray
    poses: np.ndarray
    meshes: list
    kinematic: list
    planes: list
    container: int | None


def load_screen(files: tuple[str, ...] | list[str], episodes: int, frames: int) -> list[ScreenEpisode]:
    """The first ``frames`` frames of the first ``episodes`` complete episodes of each file; ConfigError naming the
    file and the fix where a file is missing, holds fewer episodes or shorter ones."""
    from fluidmanip.data.episodes import EpisodeFile

    out = []
    for path in files:
        if not Path(path).is_file():
            raise ConfigError(f"select_data: {path} does not exist; give episode files written by fluidmanip generate")
        try:
            with EpisodeFile(path) as ef:
                if len(ef.names) < episodes:
                    raise ConfigError(f"select_data: {path} holds {len(ef.names)} complete episode(s), fewer than "
                                      f"select_episodes = {episodes}; lower select_episodes or generate more")
                for e in range(episodes):
                    ep = ef.load(e)
                    if len(ep.positions) < frames:
                        raise ConfigError(f"select_data: episode {ef.names[e]} of {path} has {len(ep.positions)} frames, "
                                          f"fewer than select_frames = {frames}; lower select_frames")
                    names = [o.name for o in ep.objects]
                    out.append(ScreenEpisode(
                        f"{Path(path).stem}:{ef.names[e]}", np.asarray(ep.positions[:frames], np.float32),
                        np.asarray(ep.poses[:frames]), [ep.mesh_of(q) for q in range(len(ep.objects))],
                        [o.kinematic for o in ep.objects], [o.plane for o in ep.objects],
                        names.index(CONTAINER) if CONTAINER in names else None))
        except DataError as exc:
            raise ConfigError(f"select_data: {exc}") from None
    return out


def screen(model, settings, device, episodes: list[ScreenEpisode]) -> dict:
    """Roll ``model`` out raw (no crossing projection, floor catch on, as the issue's raw network) over each episode.

    Returns ``{"chamfer_mm": mean over the episodes, "episodes": {name: {"chamfer_mm", "poured_gap"}}}``: the
    per-episode Chamfer distance (mm) averaged over the frames, and the largest gap of the poured fraction
    (None without a container).
    """
    import torch

    from fluidmanip.evaluation.metrics import chamfer_curve, poured_fraction
    from fluidmanip.rollout import rollout
    from fluidmanip.simulator import LearnedSimulator

    raw = dataclasses.replace(settings, crossing_offset=0.0, floor_catch=True)
    was_training = model.training
    model.eval()
    rows = {}
    try:
        with torch.no_grad():
            sim = LearnedSimulator(model, raw, device)
            for ep in episodes:
                sim.set_meshes(ep.meshes, ep.kinematic, ep.planes)
                pred, _ = rollout(sim, ep.positions, ep.poses, len(ep.positions))
                row = {"chamfer_mm": float(1e3 * np.mean(chamfer_curve(pred, ep.positions))), "poured_gap": None}
                if ep.container is not None:
                    v = ep.meshes[ep.container][0]
                    gap = poured_fraction(pred, ep.poses[:, ep.container], v) - poured_fraction(ep.positions, ep.poses[:, ep.container], v)
                    row["poured_gap"] = float(np.max(np.abs(gap)))
                rows[ep.name] = row
    finally:
        model.train(was_training)
    return {"chamfer_mm": float(np.mean([r["chamfer_mm"] for r in rows.values()])), "episodes": rows}


def best_of(history: list[dict]) -> dict | None:
    """The screen entry (``{"step", "chamfer_mm", ...}``) with the lowest Chamfer; the earliest among equals."""
    import math

    def key(h):  # a rollout that turned non-finite never wins
        c = h["chamfer_mm"]
        return (c if c is not None and math.isfinite(c) else math.inf, h["step"])

    return min(history, key=key) if history else None
