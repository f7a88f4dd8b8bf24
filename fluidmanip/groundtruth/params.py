"""Parameters of the Position Based Fluids ground truth (SI units)."""

from __future__ import annotations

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
    xsph: float = 0.01  # XSPH viscosity c (kernel scaled by the rest volume); the material's viscosity knob
    max_speed: float = 4.0  # particle speed clamp (m/s); stops a rare bad projection from exploding
    separation: float = 0.5  # particle-to-surface rest distance r_s in units of s
    friction: float = 0.1  # fraction of the tangential motion relative to a wall removed at contact [0, 1]
    boundary_density: bool = True  # walls contribute density, so the liquid does not thin next to them
    ccd: bool = True  # continuous collision check (ray along the body-relative path) against tunnelling
    max_neighbors: int = 96  # neighbour list capacity per particle (compressed liquid has ~35 within h)
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)  # world-frame gravity (m/s^2)

    def __post_init__(self):
        if self.spacing <= 0:
            raise ValueError("spacing must be positive")
        if self.substeps < 1 or self.iterations < 1:
            raise ValueError("substeps and iterations must be at least 1")
        if not 0.0 <= self.friction <= 1.0:
            raise ValueError("friction must lie in [0, 1]")
        if self.kernel_radius <= 1.0:
            raise ValueError("kernel_radius must exceed 1 (in units of spacing)")

    @property
    def h(self) -> float:
        """Kernel support radius in metres."""
        return self.kernel_radius * self.spacing

    @property
    def rest_separation(self) -> float:
        """Particle-to-surface separation r_s in metres."""
        return self.separation * self.spacing

    def for_particle_count(self, n: int) -> "PBFParams":
        """The measured setting for ``n`` particles: 4 substeps up to ~2K, 8 from ~4K on."""
        return replace(self, substeps=max(self.substeps, 8 if n > 3000 else 4))
