"""Who holds the liquid up: a learned simulator's teacher-forced support against gravity, split by where a particle is.

Liquid at rest in a jug accelerates at 0, so whatever holds it (pressure from the liquid below, the walls) must
supply ``a - g = -g`` for every particle. A network can match the liquid's mean while distributing that support
wrongly: walls that carry the particles within their contact band directly (more than their share) while the
interior sinks, which also holds liquid in a tilted jug. :func:`support_gains` measures, frame by frame and for
groups of particles, the gain ``sum(pred . true) / sum(true . true)`` of the predicted ``a - g`` on the true one
(1: the right support; 0: none, free fall), and the RMS error; :func:`support_split` steps a simulator
once from the true history at each requested frame of an episode and groups its particles as *near* (within the model's own liquid-object band of any
object), *interior* (in the container's bounding box, not near) and *out* (outside the box).
"""

from __future__ import annotations

import numpy as np

GROUPS = ("near", "interior", "out")


def support_gains(positions: np.ndarray, predicted: np.ndarray, groups: dict[str, np.ndarray], gravity: np.ndarray,
                  frames: list[int]) -> dict[str, dict]:
    """Per group, the gain and RMS error (m / frame^2) of the predicted ``a - g`` over ``frames``.

    ``positions`` ``[T, N, 3]`` true, world, m; ``predicted`` ``[T, N, 3]`` teacher-forced (frame t+1 predicted
    from the true frames up to t); ``groups`` name -> ``[len(frames), N]`` bool masks at those frames;
    ``gravity`` ``[3]`` m / frame^2. The acceleration at t is ``x[t+1] - 2 x[t] + x[t-1]``.
    Returns ``{name: {"gain", "rms_error", "rms_true", "particles"}}`` (gain NaN for an empty group).
    """
    x = np.asarray(positions, dtype=np.float64)
    p = np.asarray(predicted, dtype=np.float64)
    g = np.asarray(gravity, dtype=np.float64)
    ts = np.asarray(frames)
    if ts.min() < 1 or ts.max() + 1 >= len(x):
        raise ValueError(f"frames must lie in 1 .. {len(x) - 2} (an acceleration needs t-1 and t+1), got {ts.min()} .. {ts.max()}")
    true = x[ts + 1] - 2 * x[ts] + x[ts - 1] - g  # [F, N, 3]
    pred = p[ts + 1] - 2 * x[ts] + x[ts - 1] - g
    out = {}
    for name, mask in groups.items():
        m = np.asarray(mask, dtype=bool)
        a, b = true[m], pred[m]  # [K, 3]
        energy = float((a * a).sum())
        out[name] = {"gain": float((a * b).sum() / energy) if energy > 0 else float("nan"),
                     "rms_error": float(np.sqrt(((b - a) ** 2).sum(-1).mean())) if len(a) else float("nan"),
                     "rms_true": float(np.sqrt((a * a).sum(-1).mean())) if len(a) else float("nan"),
                     "particles": float(m.sum() / len(ts))}
    return out


def support_split(sim, positions: np.ndarray, poses: np.ndarray, container: int, container_vertices: np.ndarray,
                  frames: list[int], gravity: np.ndarray | None = None) -> dict[str, dict]:
    """:func:`support_gains` of learned simulator ``sim`` (meshes set) on one episode, with the groups of
    :data:`GROUPS`. ``container``: index of the jug among the episode's objects; ``container_vertices`` ``[V, 3]``
    its body-frame vertices (the box); ``poses`` ``[T, Q, 7]``; ``gravity`` ``[3]`` m / frame^2 (default: the
    gravity the simulator is given; required when it learned its own)."""
    if gravity is None:
        if sim.settings.gravity is None:
            raise ValueError("this simulator learned gravity; pass the data's gravity (m / frame^2)")
        gravity = sim.settings.gravity
    import torch

    from fluidmanip.geometry import pose as pose_math
    from fluidmanip.graph.build import HISTORY
    from fluidmanip.simulator import make_graph

    last = max(frames) + 2
    # One learned step from the true history at each requested frame only (frames between are never predicted).
    pred = np.array(positions[:last], dtype=np.float64)
    lo, hi = np.min(container_vertices, 0), np.max(container_vertices, 0)
    masks = {k: [] for k in GROUPS}
    for t in frames:
        if t < HISTORY:
            raise ValueError(f"frame {t} has no full history; start at frame {HISTORY} or later")
        hist = torch.as_tensor(positions[t - HISTORY:t + 1], dtype=sim.dtype, device=sim.device)
        u = torch.as_tensor(poses[t - HISTORY + 1:t + 2], dtype=sim.dtype, device=sim.device)
        with torch.no_grad():
            graph = make_graph(sim.settings, hist, u, sim.meshes)
            pred[t + 1] = sim.step(sim.init_from(hist, u[:-1], t), u[-1]).positions.cpu().numpy()
        near = np.zeros(positions.shape[1], dtype=bool)
        near[graph.edges["ol"][0].cpu().numpy()] = True
        local = pose_math.apply_inverse(np.asarray(poses[t, container], dtype=np.float64)[None], positions[t])
        inside = np.all((local >= lo) & (local <= hi), axis=1)
        masks["near"].append(near)
        masks["interior"].append(inside & ~near)
        masks["out"].append(~inside & ~near)
    return support_gains(positions[:last], pred, {k: np.stack(v) for k, v in masks.items()}, gravity, list(frames))
