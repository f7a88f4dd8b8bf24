"""How a rollout keeps a container's liquid: its density (neighbour count), the share that has left the container and
its median height in the container's frame, frame by frame, against the ground truth.

A learned simulator whose one-step error is small can still lose a still jug's liquid within a hundred frames: it
boils (the neighbour count falls as the liquid spreads and climbs out), sags (the count rises) or leaks (the share
outside grows while the jug stands). These three numbers of a short rollout from an episode's start separate them
in seconds, before a 415-frame evaluation.
"""

from __future__ import annotations

import numpy as np

from fluidmanip.geometry import pose as pose_math


def neighbour_count(x: np.ndarray, radius: float) -> float:
    """Mean number of other particles within ``radius`` (m) of each particle of ``x`` ``[N, 3]``."""
    from scipy.spatial import cKDTree

    tree = cKDTree(x)
    return float(np.mean(tree.query_ball_point(x, radius, return_length=True)) - 1.0)


def container_stats(x: np.ndarray, pose: np.ndarray, vertices: np.ndarray, radius: float) -> dict:
    """Of positions ``x`` ``[N, 3]`` (world) and a container at ``pose`` ``[7]`` with body-frame ``vertices`` ``[V, 3]``:
    ``neighbours`` (within ``radius``), ``outside`` (share of particles outside the container's body-frame bounding
    box) and ``height`` (median body-frame z of the particles, m)."""
    local = pose_math.apply_inverse(np.asarray(pose, np.float64)[None], np.asarray(x, np.float64))
    lo, hi = np.min(vertices, 0), np.max(vertices, 0)
    inside = np.all((local >= lo) & (local <= hi), axis=1)
    return {"neighbours": neighbour_count(x, radius), "outside": float(1.0 - inside.mean()),
            "height": float(np.median(local[:, 2]))}


def still_rollout(sim, positions: np.ndarray, poses: np.ndarray, container: int, container_vertices: np.ndarray,
                  frames: int, at: list[int], radius: float) -> list[dict]:
    """Roll learned simulator ``sim`` (meshes set) out over the first ``frames`` frames of an episode (``positions``
    ``[T, N, 3]``, ``poses`` ``[T, Q, 7]``) and return, for each frame of ``at``, :func:`container_stats` of the
    prediction and of the truth (``{"frame", "model", "truth"}``); ``container`` indexes the objects."""
    from fluidmanip.rollout import rollout

    if not at or min(at) < 0 or max(at) >= frames:
        raise ValueError(f"frames to report must lie in 0 .. {frames - 1}, got {at}")
    if frames > len(positions):
        raise ValueError(f"the episode has {len(positions)} frames, fewer than the {frames} asked for")
    pred, _ = rollout(sim, positions[:frames], poses[:frames], frames)
    out = []
    for t in at:
        out.append({"frame": t,
                    "model": container_stats(pred[t], poses[t, container], container_vertices, radius),
                    "truth": container_stats(positions[t], poses[t, container], container_vertices, radius)})
    return out


def screen_episodes(sim, data, episodes: list[int], container: str):
    """Yields ``(name, episode, k)`` for each position in ``episodes`` of the episode file ``data``, with ``sim``
    holding that episode's meshes and ``k`` the index of its object named ``container``. Raises ValueError naming
    the fix for a position out of range or an episode without such an object (the screens' one-line errors)."""
    from fluidmanip.data import episodes as episode_format

    with episode_format.EpisodeFile(data) as ef:
        names = episode_format.complete_episodes(ef.f)
        for e in episodes:
            if not 0 <= e < len(names):
                raise ValueError(f"episode {e} is out of range; {data} holds {len(names)}")
            ep = ef.load(e)
            objects = [o.name for o in ep.objects]
            if container not in objects:
                raise ValueError(f"episode {e} has no object {container!r} (it has {objects}); pick one with --container")
            sim.set_meshes([ep.mesh_of(q) for q in range(len(ep.objects))], [o.kinematic for o in ep.objects],
                           [o.plane for o in ep.objects])
            yield names[e], ep, objects.index(container)
