"""Support memory: a particle's last acceleration split into pair and wall pushes, carried on by the geometry.

A per-particle memory of the last acceleration (``acceleration_skip``) is an external force on each particle: it
holds a jug's liquid up after the jug has turned away beneath it, because nothing ties it to what pushed. Here the
last ``a - g`` of every particle is explained instead as pushes along the liquid's own pairs (equal and opposite,
so they cancel over the liquid) and along the walls' normals, the smallest such pushes in the least-squares
sense; the walls' pushes are then applied along the walls' normals of the present frame. The pairs' pushes cancel
over the liquid, so only walls hold its weight, and a turned wall's push turns with it: the memory of a jug that
tilts pushes along its tilted bottom, and liquid that has left every wall keeps no weight-bearing memory.

Shapes: ``N`` particles, ``E`` directed liquid-liquid edges (both directions of every pair present, as
:func:`fluidmanip.graph.neighbors.radius_pairs` gives them), ``W`` liquid-object edges.
"""

from __future__ import annotations

import torch

RIDGE = 0.005
"""Tikhonov weight of the decomposition, against the normal matrix's diagonal (about a third of a particle's number
of neighbours): at 0.005 a resting liquid's last accelerations are explained to 0.2 % (at 0.05, to 10 %) with pair pushes of
0.6 g RMS, 2.7 g at most (frame 30 of Rotation test episode 0)."""
ITERATIONS = 60
"""Conjugate-gradient iterations of the decomposition."""


def _apply(y: torch.Tensor, pair_dir: torch.Tensor, recv: torch.Tensor, send: torch.Tensor,
           wall_dir: torch.Tensor, wall_recv: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``A^T y``: each directed edge's push ``d_rs . (y_r - y_s)`` ``[E]`` and each wall's ``n . y_r`` ``[W]``."""
    return (pair_dir * (y[recv] - y[send])).sum(-1), (wall_dir * y[wall_recv]).sum(-1)


def _pair_forces(pair: torch.Tensor, pair_dir: torch.Tensor, recv: torch.Tensor, send: torch.Tensor, n: int) -> torch.Tensor:
    """``[N, 3]``: a directed edge pushes its receiver along ``d_rs`` and its sender along ``-d_rs``."""
    f = pair[:, None] * pair_dir
    return f.new_zeros((n, 3)).index_add(0, recv, f).index_add(0, send, -f)


def _wall_forces(wall: torch.Tensor, wall_dir: torch.Tensor, wall_recv: torch.Tensor, n: int) -> torch.Tensor:
    """``[N, 3]``: each wall edge pushes its particle along its normal."""
    return wall_dir.new_zeros((n, 3)).index_add(0, wall_recv, wall[:, None] * wall_dir)


def _normal_blocks(pair_dir: torch.Tensor, recv: torch.Tensor, send: torch.Tensor, wall_dir: torch.Tensor,
                   wall_recv: torch.Tensor, ridge: float, n: int):
    """``y -> (A A^T + ridge) y`` for ``y`` ``[n, 3]``, with the matrix assembled once: a 3 x 3 block per particle on
    the diagonal (its pairs' and walls' ``d d^T``, plus the ridge) and one per neighbour off it (``-d d^T`` of both
    directed edges between the two), the neighbours padded to the largest count."""
    dev = pair_dir.device
    outer = pair_dir[:, :, None] * pair_dir[:, None, :]  # [E, 3, 3]
    diag = pair_dir.new_zeros((n, 3, 3)).index_add_(0, recv, outer).index_add_(0, send, outer)
    diag = diag.index_add_(0, wall_recv, wall_dir[:, :, None] * wall_dir[:, None, :])
    diag = diag + ridge * torch.eye(3, dtype=pair_dir.dtype, device=dev)
    key = torch.cat([recv * n + send, send * n + recv])
    pairs, inverse = torch.unique(key, sorted=True, return_inverse=True)
    blocks = pair_dir.new_zeros((pairs.numel(), 3, 3)).index_add_(0, inverse, -torch.cat([outer, outer]))
    row, col = pairs // n, pairs % n
    counts = torch.bincount(row, minlength=n)
    slot = torch.arange(pairs.numel(), device=dev) - (torch.cumsum(counts, 0) - counts)[row]
    k = int(counts.max()) if pairs.numel() else 0
    off = pair_dir.new_zeros((n, k, 3, 3))
    off[row, slot] = blocks
    cols = torch.zeros((n, k), dtype=torch.int64, device=dev)  # padding reads particle 0 through a zero block
    cols[row, slot] = col
    off = off.permute(0, 2, 1, 3).reshape(n, 3, 3 * k)  # [n, 3 (row a), k * 3 (neighbour, column b)]

    def normal(y: torch.Tensor) -> torch.Tensor:
        return (diag * y[:, None, :]).sum(-1) + (off * y[cols].reshape(n, 1, 3 * k)).sum(-1)

    return normal


def decompose(b: torch.Tensor, pair_dir: torch.Tensor, recv: torch.Tensor, send: torch.Tensor,
              wall_dir: torch.Tensor, wall_recv: torch.Tensor, ridge: float | None = None,
              iterations: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """The smallest pair and wall pushes that explain ``b`` ``[N, 3]`` (accelerations, any units).

    Minimizes ``|A x - b|^2 + ridge |x|^2`` over the pushes ``x`` (one scalar per directed edge along its unit
    direction ``pair_dir`` ``[E, 3]``, acting on both its ends with opposite signs; one per wall edge along
    ``wall_dir`` ``[W, 3]`` on particle ``wall_recv``) by conjugate gradients on the dual ``(A A^T + ridge) y = b``,
    ``x = A^T y`` (``ridge``, ``iterations``: None for :data:`RIDGE`, :data:`ITERATIONS`). Returns the pushes
    ``([E], [W])``, differentiable in every input."""
    ridge = RIDGE if ridge is None else ridge
    iterations = ITERATIONS if iterations is None else iterations
    n = b.shape[0]

    def normal(y: torch.Tensor) -> torch.Tensor:
        pair, wall = _apply(y, pair_dir, recv, send, wall_dir, wall_recv)
        return _pair_forces(pair, pair_dir, recv, send, n) + _wall_forces(wall, wall_dir, wall_recv, n) + ridge * y

    if not (torch.is_grad_enabled() and any(t.requires_grad for t in (b, pair_dir, wall_dir))):
        # Nothing to differentiate (rollouts, and training, whose memory inputs are data): the normal matrix is
        # assembled once as 3 x 3 blocks, so each iteration is one gather and one product instead of four
        # scatters over the edges (216 -> 100 ms a frame at 1000 particles; the same matrix, summed in another order).
        normal = _normal_blocks(pair_dir, recv, send, wall_dir, wall_recv, ridge, n)

    # A fixed number of steps and no convergence test: graph building runs every rollout step and every training
    # window, and a test would read a scalar back from the device each step. The floors keep b = 0 (free fall) at
    # exactly zero pushes instead of 0 / 0.
    tiny = torch.finfo(b.dtype).tiny
    y = torch.zeros_like(b)
    r = b
    p = r
    rr = (r * r).sum()
    for _ in range(iterations):
        ap = normal(p)
        alpha = rr / (p * ap).sum().clamp_min(tiny)
        y = y + alpha * p
        r = r - alpha * ap
        rr_new = (r * r).sum()
        p = r + (rr_new / rr.clamp_min(tiny)) * p
        rr = rr_new
    return _apply(y, pair_dir, recv, send, wall_dir, wall_recv)


def pair_weight(x_prev: torch.Tensor, x_now: torch.Tensor, recv: torch.Tensor, send: torch.Tensor, radius: float) -> torch.Tensor:
    """``[E]`` the weight of each directed pair ``recv -> send`` in the decomposition: ``sqrt(k(r_{t-1}) k(r_t)) /
    k(R / 2)``, ``k(r) = (1 - r^2 / R^2)^3`` for ``r < R`` (else 0), ``R`` the pairs' ``radius``. It falls to 0 as a
    pair reaches ``R`` at either frame, so a pair that enters or leaves the graph changes the memory by nothing
    rather than by a share of a particle's support. Not differentiable (like the pairs' presence)."""
    def k(r: torch.Tensor) -> torch.Tensor:
        return torch.clamp(1.0 - (r / radius) ** 2, min=0.0) ** 3

    r_now = torch.linalg.norm(x_now[send] - x_now[recv], dim=-1).detach()
    r_prev = torch.linalg.norm(x_prev[send] - x_prev[recv], dim=-1).detach()
    return torch.sqrt(k(r_prev) * k(r_now)) / 0.421875  # k(R / 2) = (3 / 4)^3


def support_memory(x_prev: torch.Tensor, lag: torch.Tensor, recv: torch.Tensor, send: torch.Tensor,
                   wall_now: torch.Tensor, wall_prev: torch.Tensor, wall_recv: torch.Tensor, clip: float = 0.0,
                   ridge: float | None = None, iterations: int | None = None, x_now: torch.Tensor | None = None,
                   smooth_radius: float = 0.0) -> torch.Tensor:
    """``[N, 6]``: the last ``a - g`` ``lag`` ``[N, 3]`` (m / frame^2) explained as pushes along the pairs ``recv ->
    send`` and the walls of the previous frame: the pairs' part (along the pairs' directions at t-1), then the
    walls' part along the walls' normals at t.

    The pairs' part is kept as it was found: neighbours in a flowing liquid turn by 15-30 degrees a frame, and
    pushes that nearly cancel, applied along turned directions, no longer do. It sums to zero over the liquid
    whatever the directions, so the liquid's weight is carried by the walls' part, which turns with the walls.

    Args:
        x_prev: ``[N, 3]`` positions at frame t-1 (world, m).
        lag: ``[N, 3]`` the acceleration that took the liquid from t-1 to t, minus gravity (m / frame^2), or
            ``[K, N, 3]`` the newest K of them, read as their mean (each clipped first).
        wall_now, wall_prev: ``[W, 3]`` unit normals (from the wall into the liquid) of the liquid-object edges at
            t and the same surface's normal at t-1 (the edge's normal turned back by its object's last rotation).
        wall_recv: ``[W]`` the edges' particles.
        clip: the longest ``lag`` read (m / frame^2, longer ones keep their direction; 0: no limit), so a
            landing's kick of several g is not carried on.
        x_now, smooth_radius: with both (positions ``[N, 3]`` at t, the pairs' radius in m), each pair's share of the
            decomposition is weighted by :func:`pair_weight` (the pair's column scaled by its square root): without it,
            the smallest pushes are a discontinuous function of the pair set (one pair crossing the radius beside a
            floor particle moves its neighbour's memory by 0.10 g, tests/graph/test_memory.py); in a flow that is
            noise the memory carries on.
    """
    if clip:
        lag = lag * (clip / torch.linalg.norm(lag, dim=-1, keepdim=True).clamp_min(clip))
    if lag.ndim == 3:
        # A memory of one frame, kept whole, integrates the network's corrections: the still jug's bottom layer
        # swung about its support with a period of about five frames, growing, and the liquid went through the
        # bottom (round 10 of results/recipe/README.md). The acceleration lags' weights spread over four frames.
        lag = lag.mean(0)
    d = x_prev[send] - x_prev[recv]
    d = d / torch.linalg.norm(d, dim=-1, keepdim=True).clamp_min(1e-12)
    if x_now is not None and smooth_radius > 0:
        d = d * torch.sqrt(pair_weight(x_prev, x_now, recv, send, smooth_radius))[:, None]
    pair, wall = decompose(lag, d, recv, send, wall_prev, wall_recv, ridge, iterations)
    n = lag.shape[0]
    return torch.cat([_pair_forces(pair, d, recv, send, n), _wall_forces(wall, wall_now, wall_recv, n)], -1)
