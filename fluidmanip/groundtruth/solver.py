"""The Position Based Fluids ground-truth simulator (CPU and CUDA through Warp).

One frame (``dt``, 1/60 s by default) is ``substeps`` substeps; each substep predicts positions
under gravity, builds neighbour lists once from a ``wp.HashGrid``, runs ``iterations`` Jacobi
iterations of the one-sided density constraint ``C = max(rho / rho0 - 1, 0)`` (walls add their
density when ``boundary_density``), projects particles out of every body (with a continuous
check against tunnelling), derives velocities and applies XSPH viscosity. Kinematic bodies move
along their poses, interpolated within the frame.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from fluidmanip.geometry import pose as pose_math
from fluidmanip.geometry.query import BodyMesh, pose_to_transform
from fluidmanip.groundtruth import kernels
from fluidmanip.groundtruth.params import PBFParams
from fluidmanip.scenes.scene import Scene
from fluidmanip.state import State, simulate_frames

_WALL_SAMPLES = 64
SETTLE_DAMPING = 0.5  # velocity kept per damped settling frame
SETTLE_WINDOW = 10  # frames per undamped settling window
SETTLE_FALL = 0.9  # a window whose kinetic energy is above this share of the previous one's ends the settling
SETTLE_MAX_WINDOWS = 12  # at most this many undamped windows (2 s)
XSPH_REFERENCE_SUBSTEP = 1.0 / 240.0  # the substep at which PBFParams.xsph is the per-substep XSPH coefficient (s)


def lattice_constants(params: PBFParams) -> tuple[float, float]:
    """Rest number density ``rho0`` and the sum of squared constraint gradients ``D0`` on the lattice.

    The rest density is the poly6 kernel sum over a cubic lattice of spacing ``s`` (self included),
    so a freshly seeded block has zero density error.
    """
    s, h = params.spacing, params.h
    m = int(math.ceil(h / s))
    g = np.arange(-m, m + 1) * s
    r = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    r2 = np.sum(r * r, -1)
    inside = r2 < h * h
    poly6 = 315.0 / (64.0 * math.pi * h**9)
    rho0 = float(np.sum(poly6 * (h * h - r2[inside]) ** 3))
    rl = np.sqrt(r2[inside])
    rl = rl[rl > 0]
    grad = 45.0 / (math.pi * h**6) * (h - rl) ** 2 / rho0
    return rho0, float(np.sum(grad**2))


def wall_density_table(params: PBFParams, samples: int = _WALL_SAMPLES) -> tuple[np.ndarray, float]:
    """Density a wall adds at distance ``d`` from its surface, and its derivative.

    The wall is modelled as the liquid's own lattice continued into the solid, its first layer one
    spacing below a particle resting at the separation distance ``r_s``; lateral alignment is
    averaged out. Returns ``([samples, 2] (rho_w, d rho_w / d d), d_max)``.
    """
    s, h, rs = params.spacing, params.h, params.rest_separation
    dmax = h + rs - s
    d = np.linspace(0.0, dmax, samples)
    m = int(math.ceil(h / s)) + 1
    lat = np.arange(-m, m + 1) * s
    offs = (np.arange(6) + 0.5) / 6.0 * s
    poly6 = 315.0 / (64.0 * math.pi * h**9)
    rho = np.zeros(samples)
    for ox in offs:
        for oy in offs:
            xy2 = ((lat[:, None] + ox) ** 2 + (lat[None, :] + oy) ** 2).reshape(-1)
            for layer in range(m + 1):
                z = d + (s - rs) + layer * s
                r2 = xy2[None, :] + z[:, None] ** 2
                rho += np.sum(np.where(r2 < h * h, poly6 * np.maximum(h * h - r2, 0) ** 3, 0.0), axis=1)
    rho /= len(offs) ** 2
    drho = np.gradient(rho, d)
    drho[-1] = 0.0
    rho[-1] = 0.0
    return np.stack([rho, drho], -1).astype(np.float32), float(dmax)


def sphere_directions(k: int) -> np.ndarray:
    """``[k, 3]`` unit vectors spread evenly over the sphere (a Fibonacci lattice), float32."""
    i = np.arange(k) + 0.5
    z = 1.0 - 2.0 * i / k
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], -1).astype(np.float32)


class PBFSolver:
    """Ground-truth simulator: ``init(scene) -> State``, ``step(state, controls) -> State``.

    Args:
        params: solver settings (:class:`PBFParams`).
        device: Warp device (``"cpu"`` or ``"cuda"``); the same kernels run on both.
    """

    def __init__(self, params: PBFParams | None = None, device: str = "cpu"):
        self.params = params or PBFParams()
        self.device = device
        p = self.params
        self.rho0, d0 = lattice_constants(p)
        h = p.h
        k = kernels.Kernel()
        k.h = h
        k.h2 = h * h
        k.poly6 = 315.0 / (64.0 * math.pi * h**9)
        k.spiky = -45.0 / (math.pi * h**6)
        k.inv_rho0 = 1.0 / self.rho0
        k.eps = p.relaxation * d0
        k.xsph = p.xsph
        k.rest_volume = 1.0 / self.rho0
        table, dmax = wall_density_table(p)
        k.wall_n = len(table)
        k.wall_dmax = dmax
        self.kernel = k
        self.wall_table = wp.array(table, dtype=wp.vec2, device=device)
        self.rays = wp.array(sphere_directions(p.edge_rays), dtype=wp.vec3, device=device) if p.edge_rays else None
        self.bodies: list[BodyMesh | None] = []
        self._last: State | None = None
        self._n = -1
        self.last_clamped = 0  # particles whose speed the last frame's prediction clamped (summed over substeps)
        self.clamped_total = 0  # the same, summed since init()
        self.settle_windows = 0  # undamped settling windows the last init() ran

    # ------------------------------------------------------------------ set-up
    def _allocate(self, n: int, q: int) -> None:
        dev, kmax = self.device, self.params.max_neighbors
        self._n = n
        self.x = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.v = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.xp = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.xp2 = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.v2 = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.lam = wp.zeros(n, dtype=float, device=dev)
        self.density = wp.zeros(n, dtype=float, device=dev)
        self.nbrs = wp.zeros(n * kmax, dtype=wp.int32, device=dev)
        self.counts = wp.zeros(n, dtype=wp.int32, device=dev)
        self.clamped = wp.zeros(1, dtype=wp.int32, device=dev)
        nq = max(q, 1) * n
        self.wall_n = wp.zeros(nq, dtype=wp.vec3, device=dev)
        self.wall_off = wp.full(nq, 1.0e6, dtype=float, device=dev)
        self.wall_scale = wp.full(nq, 1.0, dtype=float, device=dev)  # edge_rays: each wall density's coverage
        # Cells hash into dim^3 buckets; a few buckets per particle suffice, and clearing the table on
        # every rebuild costs in proportion to its size, so the table grows with the liquid.
        dim = int(np.clip(2 * np.ceil(np.cbrt(max(n, 1))), 16, 128))
        self.grid = wp.HashGrid(dim, dim, dim, device=dev)

    def init(self, scene: Scene) -> State:
        """Upload the scene's bodies and liquid, settle ``scene.settle_frames`` frames, return frame 0."""
        self.scene = scene
        self.bodies = [None if o.plane else BodyMesh(o.vertices, o.faces, self.device) for o in scene.objects]
        self.plane = [o.plane for o in scene.objects]
        n = len(scene.particles)
        self._allocate(n, len(scene.objects))
        pose0 = np.asarray(scene.poses[0], dtype=np.float64)
        v0 = np.zeros((n, 3), np.float32) if scene.velocities is None else np.asarray(scene.velocities, np.float32)
        state = State(
            positions=np.asarray(scene.particles, dtype=np.float32),
            velocities=v0,
            poses=pose0,
            frame=0,
        )
        state = self._settle(state, pose0, scene.dt, scene.settle_frames)
        self.clamped_total = 0
        self._last = State(state.positions, state.velocities, pose0, 0)
        return self._last

    def _settle(self, state: State, pose: np.ndarray, dt: float, frames: int) -> State:
        """Bring the seeded liquid to rest at the poses ``pose`` before frame 0.

        The first ``frames`` frames damp the velocity (halved every frame), so the seeding's gaps
        at walls close and the sloshing they start dies; then undamped frames follow, in windows
        of ``SETTLE_WINDOW``, until the kinetic energy of a window stops falling (below
        ``SETTLE_FALL`` of the previous window's) or ``SETTLE_MAX_WINDOWS`` windows have run, so
        frame 0 carries the solver's own rest jitter and nothing of the seeding.
        """
        if frames <= 0:
            return state
        for _ in range(frames):
            state = self._advance(state, pose, dt)
            state = State(state.positions, state.velocities * np.float32(SETTLE_DAMPING), state.poses, state.frame)
        previous = np.inf
        self.settle_windows = 0
        for _ in range(SETTLE_MAX_WINDOWS):
            energy = 0.0
            for _ in range(SETTLE_WINDOW):
                state = self._advance(state, pose, dt)
                energy += float(np.mean(np.sum(state.velocities.astype(np.float64) ** 2, axis=1)))
            self.settle_windows += 1
            if energy > SETTLE_FALL * previous:
                break
            previous = energy
        return state

    # ------------------------------------------------------------------ stepping
    def step(self, state: State, controls: np.ndarray) -> State:
        """Advance one frame to the object poses ``controls`` ``[Q, 7]``."""
        controls = np.asarray(controls, dtype=np.float64)
        if controls.shape != state.poses.shape:
            raise ValueError(f"controls must have shape {state.poses.shape}, got {controls.shape}")
        return self._advance(state, controls, self.scene.dt)

    def _advance(self, state: State, target: np.ndarray, dt: float) -> State:
        p, dev, k = self.params, self.device, self.kernel
        n = self._n
        if len(state.positions) != n:
            raise ValueError(f"state has {len(state.positions)} particles, solver was set up for {n}")
        self.x.assign(wp.array(np.ascontiguousarray(state.positions, dtype=np.float32), dtype=wp.vec3, device=dev))
        self.v.assign(wp.array(np.ascontiguousarray(state.velocities, dtype=np.float32), dtype=wp.vec3, device=dev))
        sub = p.substeps
        h_sub = dt / sub
        k.xsph = p.xsph * h_sub / XSPH_REFERENCE_SUBSTEP
        friction = kernels.Friction()
        friction.band, friction.keep, friction.mu = p.band, p.drag_keep(h_sub), p.coulomb
        friction.film_mu, friction.film_n = p.film_coulomb, p.film_neighbours
        clamp_only = kernels.Friction()  # the last plane pass: back above the plane, no friction
        clamp_only.band, clamp_only.keep, clamp_only.mu, clamp_only.film_mu, clamp_only.film_n = p.rest_separation, 1.0, 0.0, 0.0, 0
        self.clamped.zero_()
        g = wp.vec3(*p.gravity)
        rs = p.rest_separation
        q = len(self.bodies)
        nb = q if p.boundary_density else 0
        kmax = p.max_neighbors
        fracs = np.arange(sub + 1) / sub
        poses = pose_math.interpolate(state.poses[None], target[None], fracs[:, None])  # [sub+1, Q, 7]
        xfs = [[pose_to_transform(poses[t, b]) for b in range(q)] for t in range(sub + 1)]
        for s in range(sub):
            wp.launch(kernels.predict, n, inputs=[self.x, self.v, self.xp, g, h_sub, p.max_speed, self.clamped], device=dev)
            self._neighbours_and_walls(self.xp, xfs[s + 1], nb)
            for _ in range(p.iterations):
                wp.launch(
                    kernels.compute_lambda, n,
                    inputs=[self.xp, self.nbrs, self.counts, kmax, k, nb, n, self.wall_n, self.wall_off, self.wall_table, self.wall_scale],
                    outputs=[self.lam, self.density], device=dev,
                )
                wp.launch(
                    kernels.apply_delta, n,
                    inputs=[self.xp, self.nbrs, self.counts, kmax, k, self.lam, nb, n, self.wall_n, self.wall_off, self.wall_table, self.wall_scale],
                    outputs=[self.xp2], device=dev,
                )
                self.xp, self.xp2 = self.xp2, self.xp
            # Planes first, so a prediction that dipped below the floor cannot slip under a mesh standing
            # on it, and again last, in case a mesh pushed a particle down.
            planes = [b for b in range(q) if self.plane[b]]
            for b in planes:
                wp.launch(kernels.collide_plane, n, inputs=[xfs[s][b], xfs[s + 1][b], self.x, self.xp, rs, friction, self.counts], device=dev)
            for b in range(q):
                if not self.plane[b]:
                    wp.launch(
                        kernels.collide_mesh, n,
                        inputs=[self.bodies[b].id, xfs[s][b], xfs[s + 1][b], self.x, self.xp, rs, p.h, friction, self.counts, int(p.ccd)],
                        device=dev,
                    )
            for b in planes:
                wp.launch(kernels.collide_plane, n, inputs=[xfs[s][b], xfs[s + 1][b], self.x, self.xp, rs, clamp_only, self.counts], device=dev)
            wp.launch(kernels.update_velocity, n, inputs=[self.x, self.xp, self.v, 1.0 / h_sub], device=dev)
            if p.xsph > 0.0:
                wp.launch(kernels.xsph_viscosity, n, inputs=[self.x, self.v, self.nbrs, self.counts, kmax, k], outputs=[self.v2], device=dev)
                self.v, self.v2 = self.v2, self.v
        self.last_clamped = int(self.clamped.numpy()[0])
        self.clamped_total += self.last_clamped
        out = State(
            positions=self.x.numpy().copy(),
            velocities=self.v.numpy().copy(),
            poses=np.array(target, dtype=np.float64),
            frame=state.frame + 1,
        )
        self._last = out
        return out

    def _neighbours_and_walls(self, x: wp.array, xfs: list, nb: int) -> None:
        """Neighbour lists of ``x`` and, for ``nb`` bodies, every particle's nearest wall plane at poses ``xfs``."""
        p, dev, n = self.params, self.device, self._n
        self.grid.build(x, p.h)
        wp.launch(kernels.build_neighbors, n, inputs=[self.grid.id, x, p.h, p.max_neighbors], outputs=[self.nbrs, self.counts], device=dev)
        for b in range(nb):
            if self.plane[b]:
                wp.launch(kernels.wall_planes_plane, n, inputs=[xfs[b], b, n, self.wall_n, self.wall_off], device=dev)
            else:
                wp.launch(
                    kernels.wall_planes_mesh, n,
                    inputs=[self.bodies[b].id, xfs[b], x, self.kernel.wall_dmax, b, n, self.wall_n, self.wall_off],
                    device=dev,
                )
                if self.rays is not None:
                    wp.launch(
                        kernels.wall_coverage_mesh, n,
                        inputs=[self.bodies[b].id, xfs[b], x, self.kernel.wall_dmax, p.h, self.rays, b, n, self.wall_scale],
                        device=dev,
                    )

    def wall_coverage(self) -> np.ndarray:
        """``[Q, N]`` the factor each body's wall density takes at each particle of the last returned state: with
        ``edge_rays``, the share of the tangent half-space behind the body's surface (1 at a flat wall, below 1 at
        a convex edge, above 1 in a concave corner); 1 for planes, for bodies out of reach and without edge rays."""
        state = self._last
        if state is None:
            raise RuntimeError("wall_coverage() needs a state: call init() first")
        n, q = self._n, len(self.bodies)
        self.wall_scale.fill_(1.0)
        x = wp.array(np.ascontiguousarray(state.positions, dtype=np.float32), dtype=wp.vec3, device=self.device)
        self._neighbours_and_walls(x, [pose_to_transform(p) for p in state.poses], q)
        return self.wall_scale.numpy()[: q * n].reshape(q, n).copy()

    def densities(self) -> np.ndarray:
        """``[N]`` density ratios rho / rho0 of the last returned state (after its collisions), walls included
        when ``boundary_density``; the neighbour counts in ``counts`` are those of the same positions."""
        state = self._last
        if state is None:
            raise RuntimeError("densities() needs a state: call init() first")
        p, dev, n = self.params, self.device, self._n
        nb = len(self.bodies) if p.boundary_density else 0
        x = wp.array(np.ascontiguousarray(state.positions, dtype=np.float32), dtype=wp.vec3, device=dev)
        self._neighbours_and_walls(x, [pose_to_transform(q) for q in state.poses], nb)
        wp.launch(
            kernels.compute_lambda, n,
            inputs=[x, self.nbrs, self.counts, p.max_neighbors, self.kernel, nb, n, self.wall_n, self.wall_off, self.wall_table, self.wall_scale],
            outputs=[self.lam, self.density], device=dev,
        )
        return self.density.numpy().copy()


def simulate(scene: Scene, params: PBFParams | None = None, device: str = "cpu", progress: bool = False) -> np.ndarray:
    """Run ``scene`` through the ground truth; returns positions ``[T, N, 3]`` float32 (frame 0 included)."""
    return simulate_frames(PBFSolver(params, device), scene, progress=progress)
