"""Parameters of the Position Based Fluids ground truth (SI units)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace


@dataclass(frozen=True)
class PBFParams:
    """Solver settings. Lengths are metres, times seconds.

    The defaults are the 1K-particle setting (6 mm lattice, 4 substeps x 4 Jacobi iterations per
    1/60 s frame); :meth:`for_particle_count` raises substeps for larger liquids.
    """

    spacing: float = 0.006  # lattice spacing s of the liquid (m); one particle per s^3 at rest
    kernel_radius: float = 2.0  # SPH support radius h in units of s
    substeps: int = 4  # substeps per frame
    iterations: int = 4  # Jacobi density iterations per substep
    relaxation: float = 0.01  # constraint-force mixing eps as a fraction of the lattice's sum of squared gradients
    xsph: float = 0.01  # XSPH viscosity c per reference substep of 1/240 s (scaled by substep / (1/240 s), so the smoothing per second does not depend on the substep count)
    max_speed: float = 12.0  # particle speed clamp (m/s), applied in the prediction only; free fall reaches it after 7.3 m; counted in `clamped`
    separation: float = 0.5  # particle-to-surface rest distance r_s in units of s
    friction: float = 0.5  # wall drag rate k (1/s): a particle in contact keeps exp(-k t) of its tangential velocity relative to the wall; 0 is a slip wall, .inf no-slip
    coulomb: float = 0.0  # kinetic Coulomb coefficient of the wall contact: a sliding particle decelerates by coulomb x its normal acceleration
    film_coulomb: float = 0.5  # extra Coulomb coefficient for particles with fewer than film_neighbours neighbours within h: contact-line pinning of films and drops
    film_neighbours: int = 10  # neighbour count below which a particle counts as film (a lattice monolayer has 8 within h = 2 s, a double layer 17, the bulk 32)
    contact_band: float = 1.0  # distance from a surface (units of s) within which a particle feels the wall drag: the first layer (at r_s = 0.5 s), not the second (1.5 s)
    boundary_density: bool = True  # walls contribute density, so the liquid does not thin next to them
    edge_rays: int = 0  # with boundary_density: rays per particle that scale a mesh wall's density by the share of the tangent half-space behind its surface (edges and corners); 0: the tangent half-space alone
    ccd: bool = True  # continuous collision check (ray along the body-relative path) against tunnelling
    max_neighbors: int = 96  # neighbour list capacity per particle (compressed liquid has ~35 within h)
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)  # world-frame gravity (m/s^2)

    def __post_init__(self):
        if self.spacing <= 0:
            raise ValueError("spacing must be positive")
        if self.substeps < 1 or self.iterations < 1:
            raise ValueError("substeps and iterations must be at least 1")
        if not self.friction >= 0.0:
            raise ValueError("friction is a wall drag rate in 1/s and must be >= 0 (.inf for a no-slip wall)")
        if not (self.coulomb >= 0.0 and self.film_coulomb >= 0.0):
            raise ValueError("coulomb and film_coulomb must be >= 0")
        if not self.separation < self.contact_band:
            raise ValueError("contact_band must exceed separation (both in units of spacing)")
        if not self.max_speed > 0.0:
            raise ValueError("max_speed must be positive")
        if self.edge_rays < 0:
            raise ValueError("edge_rays must be >= 0 (0: the tangent half-space wall density)")
        if self.kernel_radius <= 1.0:
            raise ValueError("kernel_radius must exceed 1 (in units of spacing)")

    @property
    def h(self) -> float:
        """Kernel support radius in metres."""
        return self.kernel_radius * self.spacing

    @property
    def band(self) -> float:
        """Wall-drag contact distance in metres."""
        return self.contact_band * self.spacing

    def drag_keep(self, dt_sub: float) -> float:
        """Fraction of the tangential wall-relative velocity kept over one substep ``dt_sub``."""
        return math.exp(-self.friction * dt_sub) if math.isfinite(self.friction) else 0.0

    @property
    def rest_separation(self) -> float:
        """Particle-to-surface separation r_s in metres."""
        return self.separation * self.spacing

    def for_particle_count(self, n: int) -> "PBFParams":
        """The measured setting for ``n`` particles: 4 substeps up to ~2K, 8 from ~4K on."""
        return replace(self, substeps=max(self.substeps, 8 if n > 3000 else 4))
