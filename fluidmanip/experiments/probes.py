"""Physics probes of a learned simulator: small scenes with a known answer, away from the training data.

:func:`free_fall`: a 3 x 3 x 3 lattice block released 3 m above a floor falls freely; the ground
truth accelerates at g until it lands (reached after 0.78 s, 7.7 m/s). A network that learned the
accelerations of the speeds it saw and nothing of gravity stops accelerating beyond them.
"""

from __future__ import annotations

import numpy as np
import trimesh

from fluidmanip.graph.build import HISTORY


def free_fall(sim, spacing: float, frames: int = 45, g: float = 9.81, dt: float = 1.0 / 60.0) -> dict:
    """Roll ``sim`` (a :class:`fluidmanip.simulator.LearnedSimulator`) out on a free-falling block.

    Returns the block's mean downward acceleration over the last 10 frames as a fraction of ``g``,
    its final speed against ``g t``, and how much its mean neighbour distance changed (compression).
    """
    from fluidmanip.geometry import pose
    from fluidmanip.rollout import rollout

    floor = trimesh.creation.box([4.0, 4.0, 0.02])
    floor.apply_translation([0, 0, -0.01])
    sim.set_meshes([(floor.vertices, floor.faces)], [False], [True])
    g_frame = g * dt * dt
    block = np.stack(np.meshgrid(*[np.arange(3) * spacing] * 3, indexing="ij"), -1).reshape(-1, 3) + [0, 0, 3.0]
    k = np.arange(frames, dtype=np.float64)[:, None, None]
    truth = block[None] - np.array([0, 0, 0.5 * g_frame]) * k * (k + 1)  # semi-implicit Euler from rest
    poses = np.broadcast_to(pose.make_pose([0, 0, 0]), (frames, 1, 7)).copy()
    pred, _ = rollout(sim, truth.astype(np.float32), poses, frames)
    z = pred[:, :, 2].astype(np.float64).mean(1)
    acc = -(z[2:] - 2 * z[1:-1] + z[:-2])[-10:].mean() / g_frame
    speed = -(z[-1] - z[-2]) / dt
    spread = lambda x: np.linalg.norm(x - x.mean(0), axis=1).mean()  # noqa: E731
    return {"acceleration_over_g": float(acc), "speed": float(speed), "speed_truth": float(g * (frames - 1) * dt),
            "size_change": float(spread(pred[-1]) / spread(pred[HISTORY]) - 1.0)}
