"""Physics probes of a learned simulator: small scenes with a known answer, away from the training data.

:func:`free_fall`: a 3 x 3 x 3 lattice block released 3 m above a floor falls freely; the ground
truth accelerates at g until it lands (reached after 0.78 s, 7.7 m/s). A network that learned the
accelerations of the speeds it saw and nothing of gravity stops accelerating beyond them.

:func:`lone_drop`: one particle 3 m above a floor, far from anything, whose last step was kicked upwards
(as a crossing projection's correction or a splash does). The truth from then on is free fall: its
acceleration is g whatever came before. A network that reads its own past accelerations may instead
keep them up, and the drop climbs away frame after frame.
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


def lone_drop(sim, spacing: float, kick: float = 0.004, frames: int = 30, g: float = 9.81, dt: float = 1.0 / 60.0) -> dict:
    """Roll ``sim`` out on a lone particle 3 m above a floor, falling from rest, twice: as it is, and with
    an extra upward acceleration of ``kick`` (m / frame^2) in its last history step.

    Returns, over the predicted frames: ``excess_over_g``, the mean upward acceleration the network adds to
    free fall without the kick, as a fraction of g (0 for a network that learned free fall); ``memory``,
    how much of the kick it adds on average after the kick (the kicked run's excess minus the plain
    run's, over ``kick``; 0 for a network that forgets it); ``memory_late``, the same over the last 10
    frames (above ``memory``: the kick grows); and ``height_gain``, how far above the free-fall truth the
    kicked drop is at the last frame (m).
    """
    from fluidmanip.geometry import pose
    from fluidmanip.rollout import rollout

    floor = trimesh.creation.box([4.0, 4.0, 0.02])
    floor.apply_translation([0, 0, -0.01])
    sim.set_meshes([(floor.vertices, floor.faces)], [False], [True])
    g_frame = g * dt * dt
    k = np.arange(frames, dtype=np.float64)
    poses = np.broadcast_to(pose.make_pose([0, 0, 0]), (frames, 1, 7)).copy()
    runs = {}
    for name, extra in (("plain", 0.0), ("kicked", kick)):
        z = 3.0 - 0.5 * g_frame * k * (k + 1)  # free fall from rest (semi-implicit Euler), clear of the floor
        z[HISTORY:] += extra * (k[HISTORY:] - HISTORY + 1)  # the kick in the last history step, then free fall
        truth = np.zeros((frames, 1, 3))
        truth[:, 0, 2] = z
        pred, _ = rollout(sim, truth.astype(np.float32), poses, frames)
        zp = pred[:, 0, 2].astype(np.float64)
        runs[name] = ((zp[2:] - 2 * zp[1:-1] + zp[:-2])[HISTORY - 1:] + g_frame, zp[-1] - z[-1])  # predicted steps only
    plain, kicked = runs["plain"][0], runs["kicked"][0]
    return {"excess_over_g": float(plain.mean() / g_frame), "memory": float((kicked - plain).mean() / kick),
            "memory_late": float((kicked - plain)[-10:].mean() / kick), "height_gain": float(runs["kicked"][1])}
