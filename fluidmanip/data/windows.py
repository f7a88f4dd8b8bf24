"""Training windows from episode files, with random-walk input noise.

A window at frame t holds positions at frames t-H .. t+1 (H + 1 inputs and the target frame) and
poses at t-H+1 .. t+1. Objects' poses are given, never noised.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from fluidmanip.data.episodes import EpisodeFile
from fluidmanip.errors import DataError
from fluidmanip.geometry.query import closest_faces
from fluidmanip.graph.build import HISTORY, SceneMeshes, surface_points
from fluidmanip.integrator import acceleration


@dataclass(eq=False)
class Window:
    positions: torch.Tensor  # [H + 2, N, 3]: inputs t-H .. t, then the target t+1
    poses: torch.Tensor  # [H + 1, Q, 7]: t-H+1 .. t+1
    meshes: SceneMeshes


class EpisodeSet:
    """Episodes of one or more files held in memory, with their meshes on ``device``."""

    def __init__(self, paths: list[str | Path], device: str | torch.device = "cpu", max_episodes: int | None = None):
        self.device = torch.device(device)
        self.positions: list[torch.Tensor] = []
        self.poses: list[torch.Tensor] = []
        self.meshes: list[SceneMeshes] = []
        self.spacing: float | None = None
        self.gravity_frame: tuple[float, float, float] | None = None  # gravity per frame^2 (m), from the files' gravity and dt
        cache: dict[tuple, SceneMeshes] = {}
        for path in paths:
            with EpisodeFile(path) as ef:
                spacing = float(ef.meta["spacing"])
                if self.spacing is not None and abs(spacing - self.spacing) > 1e-12:
                    raise DataError(f"{path} has particle spacing {spacing}, other files {self.spacing}; train on one spacing")
                self.spacing = spacing
                if "gravity" in ef.meta and "dt" in ef.meta:
                    g = np.asarray(ef.meta["gravity"], dtype=np.float64) * float(ef.meta["dt"]) ** 2
                    self.gravity_frame = tuple(float(c) for c in g)
                for name in ef.names:
                    if max_episodes is not None and len(self.positions) >= max_episodes:
                        break
                    ep = ef.load(name)
                    if ep.positions.shape[0] < HISTORY + 2:
                        raise DataError(f"{path} episode {name} has {ep.positions.shape[0]} frames; at least {HISTORY + 2} are needed")
                    key = (str(path),) + tuple((o.mesh, o.kinematic) for o in ep.objects)
                    if key not in cache:
                        cache[key] = SceneMeshes.from_arrays([ep.mesh_of(k) for k in range(len(ep.objects))],
                                                             [o.kinematic for o in ep.objects], device=self.device,
                                                             planes=[o.plane for o in ep.objects])
                    self.positions.append(torch.as_tensor(ep.positions, device=self.device))
                    self.poses.append(torch.as_tensor(ep.poses, dtype=torch.float32, device=self.device))
                    self.meshes.append(cache[key])
        if not self.positions:
            raise DataError(f"no complete episodes in {', '.join(map(str, paths))}")

    def __len__(self) -> int:
        return len(self.positions)

    def frames(self, i: int) -> int:
        return self.positions[i].shape[0]

    def window(self, i: int, t: int) -> Window:
        """The window of episode ``i`` at frame ``t`` (``H <= t <= T - 2``)."""
        return Window(self.positions[i][t - HISTORY:t + 2], self.poses[i][t - HISTORY + 1:t + 2], self.meshes[i])

    def sample(self, rng: np.random.Generator) -> tuple[int, int]:
        i = int(rng.integers(len(self)))
        return i, int(rng.integers(HISTORY, self.frames(i) - 1))


def noisy_inputs(w: Window, noise_std: float, generator: torch.Generator | None = None,
                 correction: float = 0.0, drift_std: float = 0.0, compression: float = 0.0,
                 spacing: float = 0.0, lag_offset_std: float = 0.0, intrusion: float = 0.0,
                 band: float = 0.0, restore_pole: float | None = None,
                 intrusion_ramp: int = 0, drift_walls: bool = False,
                 drift_correction: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """Noised input positions ``[H + 1, N, 3]`` and the corrected target acceleration ``[N, 3]``.

    Random-walk noise as in GNS: velocity noise of std ``noise_std / sqrt(H)`` per step, summed over
    the history, so the last input position has noise of std ``noise_std``. With ``correction`` 0 (GNS)
    the target takes the noisy last position to the true next position plus the last position's noise:
    the model learns to undo velocity noise but keeps position errors. ``correction`` c in [0, 1] removes
    the share c of the position noise as well (1: the target is the true next position), so the model
    also learns to push a particle that has come too close to a wall or its neighbours back to where the
    data keep it: the restoring response that a rollout's drift needs.

    ``drift_std`` (m / frame): one velocity offset ``dv`` ~ N(0, drift_std^2) per axis for the whole window,
    added to every input velocity (frame t-j moves by ``-j dv``; the last input position stays), while the
    target still lands on the true next position. A liquid that lags behind its moving container in a
    rollout looks like this; with Galilean-invariant features only the walls reveal the offset, so the
    model learns to make a liquid in contact co-move with its walls. ``drift_walls`` (with the contact ``band`` in m)
    removes only the offset's part into the walls instead: a particle at distance ``d`` from its nearest surface
    within ``band`` (the objects at frame t) loses ``(1 - d / band) max(0, dv . n) n`` of it (``n`` the unit vector
    towards that surface) and keeps the rest, and a particle beyond the band keeps all of it, as a liquid's
    relative motion goes on in the ground truth where no wall stops it: sliding along a wall and flowing out of a
    tilted jug are not undone (:func:`drift_kept`). ``drift_correction`` c in [0, 1] removes only the share c of
    what the target would remove (1: all of it; 0: the offset goes on, as Galilean invariance alone would have it):
    a rollout that answers its offsets so lets them decay as ``(1 - c)^t`` rather than in one frame.

    ``compression`` (a share, with the particle ``spacing`` in m): one squeeze ``s`` ~ U(0, compression) per window
    that moves every particle down (world -z, the data's gravity axis) by ``s`` spacings per lattice layer of liquid
    below it (:func:`fluidmanip.graph.build.liquid_head` looking down, columns 1.5 spacings wide), the same shift
    in every input frame, while the target still lands on the true next position. A column that sags in a rollout
    looks like this: compressed from its bottom up, denser than any window of the data, until it leaks through
    its container; the model learns to push it back up.

    ``lag_offset_std`` (m / frame^2): one acceleration offset ``b`` ~ N(0, lag_offset_std^2) per axis for the whole
    window, added to every acceleration of the input history while the last position and velocity stay (frame
    t-j moves by ``j (j - 1) / 2 b``) and the target is unchanged. A learned liquid that keeps holding itself up
    by its last accelerations where nothing holds it (in a turned jug) looks like this; the model learns
    that a support its walls and neighbours do not explain is not to be kept.

    ``intrusion`` (spacings, with ``spacing`` and the contact ``band`` in m): one depth ``s`` ~ U(0, intrusion) per window
    that moves every particle within ``band`` of an object's surface (the objects at frame t, as the invariant
    features meet them) towards it, by ``s (1 - d / band)`` spacings at distance ``d`` (:func:`wall_shift`), the same
    shift in every input frame, while the target still lands on the true next position. A liquid that sags into a
    wall in a rollout looks like this, its nearest layer at the surface or in the solid, closer than any window of
    the data: the model learns to push it back out in one frame, as the ground truth's collision step does.
    ``intrusion_ramp`` R >= 1 builds the shift up over the last R frames instead (frame t-j shifted by ``max(0, 1 - j /
    R)`` of it): the particle moves into the wall within the history, as a rollout's drifting particle does, so
    its path shows the face it entered through (``GraphSettings.wall_entry``).

    ``restore_pole`` p in [0, 1) (None: the targets above): every perturbation of the inputs (noise, drift,
    compression, intrusion) is answered alike. With ``E_t``, ``E_{t-1}`` ``[N, 3]`` the inputs' errors at the last two
    frames, the target acceleration is the true one minus ``K E_t + D (E_t - E_{t-1})``, ``K = (1 - p)^2``,
    ``D = 1 - p^2``. A rollout that answers its own errors so decays them as ``p^t`` (a double pole at p of
    ``e_{t+1} = (2 - K - D) e_t - (1 - D) e_{t-1}``); p = 0 is ``correction`` 1's return in one frame, which turns
    unstable once the network over-answers by a third (a pole at -1 for a gain of 4/3), while p = 0.5 stands
    a gain up to 16/7. The noise's ``correction`` must then be 1 (p sets it).
    """
    if intrusion_ramp < 0:
        raise ValueError(f"intrusion_ramp must be at least 0 (0: the same shift in every frame), got {intrusion_ramp}")
    if not 0.0 <= drift_correction <= 1.0:
        raise ValueError(f"drift_correction must lie in [0, 1], got {drift_correction}")
    if restore_pole is not None and not (0.0 <= restore_pole < 1.0 and correction == 1.0):
        raise ValueError(f"restore_pole must lie in [0, 1) with correction 1, got {restore_pole} with {correction}")
    x = w.positions[:-1]
    x_true = x
    target = w.positions[-1]
    kept = None  # [N, 3] the part of the drift's offset the target keeps (drift_walls, drift_correction); None: none
    h = x.shape[0] - 1
    if noise_std > 0:
        vel_noise = torch.randn(x[1:].shape, generator=generator, dtype=x.dtype, device="cpu").to(x.device) * (noise_std / h**0.5)
        pos_noise = torch.cat([torch.zeros_like(x[:1]), vel_noise.cumsum(0)], 0)
        x = x + pos_noise
        target = target + (1.0 - correction) * pos_noise[-1]
    if drift_std > 0:
        dv = torch.randn(3, generator=generator, dtype=x.dtype, device="cpu").to(x.device) * drift_std
        back = torch.arange(h, -1, -1, dtype=x.dtype, device=x.device)  # frames before t: H .. 0
        x = x - back[:, None, None] * dv
        if drift_walls:
            kept = drift_kept(x_true[-1], w.poses[-2], w.meshes, dv, band)
        if drift_correction != 1.0:
            removed = dv[None, :] - (kept if kept is not None else torch.zeros_like(x[-1]))
            kept = dv[None, :] - drift_correction * removed
    if compression > 0:
        x = x + squeeze_shift(x[-1], compression, spacing, generator)[None]
    if lag_offset_std > 0:
        b = torch.randn(3, generator=generator, dtype=x.dtype, device="cpu").to(x.device) * lag_offset_std
        j = torch.arange(h, -1, -1, dtype=x.dtype, device=x.device)  # frames before t: H .. 0
        x = x + (0.5 * j * (j - 1))[:, None, None] * b
    if intrusion > 0:
        shift = wall_shift(x[-1], w.poses[-2], w.meshes, intrusion, spacing, band, generator)
        if intrusion_ramp > 0:
            back = torch.arange(h, -1, -1, dtype=x.dtype, device=x.device)  # frames before t: H .. 0
            x = x + torch.clamp(1.0 - back / intrusion_ramp, min=0.0)[:, None, None] * shift
        else:
            x = x + shift[None]
    if restore_pole is not None:
        k, d = (1.0 - restore_pole) ** 2, 1.0 - restore_pole ** 2
        e_now, e_before = x[-1] - x_true[-1], x[-2] - x_true[-2]
        # x_{t+1} = x_t + v_t + a: keeping (1 - K) E_t + (1 - D) (E_t - E_{t-1}) of the errors in the next position
        # is the acceleration a_true - K E_t - D (E_t - E_{t-1}).
        target = w.positions[-1] + (1.0 - k) * e_now + (1.0 - d) * (e_now - e_before)
        if kept is not None:
            target = target + d * kept  # the errors' answer above removes D dv of a drift; it keeps the part kept
    elif kept is not None:
        target = target + kept
    return x, acceleration(target, x[-1], x[-2])


def nearest_walls(x: torch.Tensor, poses: torch.Tensor, meshes: SceneMeshes, band: float
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """For positions ``x`` ``[N, 3]`` (m, world) and the objects at ``poses`` ``[Q, 7]``: the unit vector ``[N, 3]``
    towards each particle's nearest surface within ``band`` (m) and the distance ``[N]`` to it (m). Particles beyond
    the band, or inside a solid, get a zero vector and the distance ``band``."""
    towards = torch.zeros_like(x)
    nearest = torch.full((x.shape[0],), float(band), dtype=x.dtype, device=x.device)
    if meshes is None or meshes.num_objects == 0 or x.shape[0] == 0 or band <= 0:
        return towards, nearest
    for k in range(meshes.num_objects):
        face, uv, dist = closest_faces(meshes.bodies[k], poses[k], x, band)
        dist = torch.as_tensor(dist, dtype=x.dtype, device=x.device)
        hit = torch.nonzero((face >= 0) & (dist > 0) & (dist < nearest)).squeeze(1)
        if hit.numel() == 0:
            continue
        to = surface_points(meshes, k, poses[k], x[hit], face[hit], uv[hit]).to(x.dtype) - x[hit]
        towards[hit] = to / torch.linalg.norm(to, dim=-1, keepdim=True).clamp_min(1e-12)
        nearest[hit] = dist[hit]
    return towards, nearest


def drift_kept(x: torch.Tensor, poses: torch.Tensor, meshes: SceneMeshes, dv: torch.Tensor, band: float) -> torch.Tensor:
    """``[N, 3]`` the part of a drift's velocity offset ``dv`` ``[3]`` (m / frame) that :func:`noisy_inputs`'
    ``drift_walls`` keeps for positions ``x`` ``[N, 3]`` (m, world) and the objects at ``poses``: all of it, less
    ``(1 - d / band) max(0, dv . n) n`` for a particle at distance ``d`` from its nearest surface within ``band``
    (``n`` towards it)."""
    if band <= 0:
        raise ValueError("drift_walls needs the contact band (m)")
    n, d = nearest_walls(x, poses, meshes, band)
    into = torch.clamp(n @ dv, min=0.0) * torch.clamp(1.0 - d / band, min=0.0)
    return dv[None, :] - into[:, None] * n


def wall_shift(x: torch.Tensor, poses: torch.Tensor, meshes: SceneMeshes, intrusion: float, spacing: float, band: float,
               generator: torch.Generator | None = None) -> torch.Tensor:
    """``[N, 3]`` the displacement of :func:`noisy_inputs`' ``intrusion`` for positions ``x`` ``[N, 3]`` (m, world) and
    the objects at ``poses`` ``[Q, 7]``: towards the nearest surface within ``band`` (m), by ``s (1 - d / band)``
    spacings at distance ``d`` from it, ``s`` ~ U(0, intrusion) drawn from ``generator``. Particles beyond the band,
    and any already inside a solid, stay."""
    if spacing <= 0 or band <= 0:
        raise ValueError("intrusion needs the particle spacing and the contact band (m)")
    s = float(torch.rand((), generator=generator)) * intrusion
    towards, nearest = nearest_walls(x, poses, meshes, band)
    return (s * spacing) * (1.0 - nearest[:, None] / band) * towards


def squeeze_shift(x: torch.Tensor, compression: float, spacing: float, generator: torch.Generator | None = None) -> torch.Tensor:
    """``[N, 3]`` the displacement of :func:`noisy_inputs`' ``compression`` for positions ``x`` ``[N, 3]`` (m): down
    by ``s`` spacings per layer below, ``s`` ~ U(0, compression) drawn from ``generator``."""
    from fluidmanip.graph.build import lattice_column, liquid_head

    if spacing <= 0:
        raise ValueError("compression needs the particle spacing (m)")
    s = float(torch.rand((), generator=generator)) * compression
    up = torch.tensor([0.0, 0.0, 1.0], dtype=x.dtype, device=x.device)
    below = liquid_head(x, up, 1.5 * spacing, lattice_column(1.5))  # gravity reversed: the liquid below, in layers
    return -(s * spacing) * below[:, None] * up
