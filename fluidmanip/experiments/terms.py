"""Which of a learned step's terms holds a container's liquid: the mean of each term of the network's output over
the particles inside the container, in the container's frame.

The pairwise network's acceleration is a sum of terms (pair forces, wall push, drag and hold, the acceleration lags or
the support memory, a constant; :meth:`fluidmanip.models.full.FullModel.forward` with ``parts``). In a liquid at rest
their mean over a container's particles must cancel gravity, and which term does it tells what the network has
learned: walls that bear the weight, or a memory of the last support that bears it wherever the container turns.
"""

from __future__ import annotations

import numpy as np
import torch

from fluidmanip.geometry import pose as pose_math


def term_means(sim, history: np.ndarray, poses: np.ndarray, container: int, container_vertices: np.ndarray) -> dict:
    """One learned step of ``sim`` (a pairwise network, meshes set) from ``history`` ``[H + 1, N, 3]`` with object
    poses ``poses`` ``[H + 1, Q, 7]`` (frames t-H+1 .. t+1, as :func:`fluidmanip.simulator.make_graph` takes them).

    Returns ``{"particles": n, "gravity": [3], term: [3], ...}``: the mean of each term (m / frame^2) over the ``n``
    particles inside the body-frame bounding box of object ``container`` at frame t, and gravity, all in the
    container's frame at t; ``"total"`` is the mean predicted acceleration minus gravity."""
    from fluidmanip.simulator import make_graph

    if sim.settings.gravity is None:
        raise ValueError("the terms are split against the given gravity; this network learned its own")
    x = torch.as_tensor(history, dtype=sim.dtype, device=sim.device)
    u = torch.as_tensor(poses, dtype=sim.dtype, device=sim.device)
    parts: dict = {}
    with torch.no_grad():
        g = make_graph(sim.settings, x, u, sim.meshes)
        out = sim.model(g, parts)
    if "decoder" in parts:
        raise ValueError("the terms need a pairwise network (pairwise: true); this one decodes one vector per particle")
    pose_t = np.asarray(poses[-2, container], np.float64)
    local = pose_math.apply_inverse(pose_t[None], np.asarray(history[-1], np.float64))
    lo, hi = np.min(container_vertices, 0), np.max(container_vertices, 0)
    inside = np.all((local >= lo) & (local <= hi), axis=1)
    turn = np.concatenate([[0.0, 0.0, 0.0], pose_t[3:]])  # rotation only: directions into the container's frame

    def body(v) -> list[float]:
        return pose_math.apply_inverse(turn, np.asarray(v, np.float64)[None])[0].tolist()

    target = sim.model.target
    total = (out * target.std + target.mean).cpu().numpy()
    res = {"particles": int(inside.sum()), "gravity": body(sim.settings.gravity)}
    if inside.any():
        res["total"] = body(total[inside].mean(0))
        for k, v in parts.items():
            if k not in ("walls", "mean"):
                res[k] = body(v.cpu().numpy()[inside].mean(0))
    return res
