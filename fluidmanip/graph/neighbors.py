"""Fixed-radius neighbour search on the tensors' own device (Warp ``HashGrid`` with torch interop).

Two passes over a hash grid built on the target points: count the neighbours of every query,
prefix-sum the counts into offsets, then write the pairs. Nothing leaves the device, so on a GPU
graph building does not stall on the CPU (the bottleneck the paper reports for its model).
"""

from __future__ import annotations

import torch
import warp as wp

from fluidmanip.warp_init import init as _init_warp

_init_warp()

_GRID_DIM = 128


def warp_device(device: torch.device) -> str:
    """Warp's name for a torch device."""
    device = torch.device(device)
    if device.type == "cuda":
        return f"cuda:{device.index if device.index is not None else torch.cuda.current_device()}"
    return "cpu"


@wp.kernel
def _count(grid: wp.uint64, queries: wp.array(dtype=wp.vec3), points: wp.array(dtype=wp.vec3), r: float, exclude_self: int,
           counts: wp.array(dtype=wp.int32)):
    i = wp.tid()
    xi = queries[i]
    c = int(0)
    j = int(0)
    q = wp.hash_grid_query(grid, xi, r)
    while wp.hash_grid_query_next(q, j):
        if exclude_self == 0 or j != i:
            d = points[j] - xi
            if wp.dot(d, d) < r * r:
                c += 1
    counts[i] = c


@wp.kernel
def _fill(grid: wp.uint64, queries: wp.array(dtype=wp.vec3), points: wp.array(dtype=wp.vec3), r: float, exclude_self: int,
          offsets: wp.array(dtype=wp.int32), recv: wp.array(dtype=wp.int32), send: wp.array(dtype=wp.int32)):
    i = wp.tid()
    xi = queries[i]
    k = offsets[i]
    j = int(0)
    q = wp.hash_grid_query(grid, xi, r)
    while wp.hash_grid_query_next(q, j):
        if exclude_self == 0 or j != i:
            d = points[j] - xi
            if wp.dot(d, d) < r * r:
                recv[k] = i
                send[k] = j
                k += 1


_grids: dict[str, wp.HashGrid] = {}


def radius_pairs(queries: torch.Tensor, radius: float, points: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """All pairs closer than ``radius``.

    Args:
        queries: ``[N, 3]`` positions (any float dtype; searched in float32).
        radius: search radius, same units.
        points: ``[M, 3]`` targets; ``None`` searches ``queries`` against themselves, excluding i == j.

    Returns:
        ``(recv [E], send [E])`` int64 on the queries' device: ``|points[send] - queries[recv]| < radius``,
        sorted by ``recv``, then ``send``.
    """
    device = queries.device
    self_search = points is None
    q = queries.detach().to(torch.float32).contiguous()
    p = q if self_search else points.detach().to(torch.float32).contiguous()
    n = q.shape[0]
    empty = torch.zeros(0, dtype=torch.int64, device=device)
    if n == 0 or p.shape[0] == 0:
        return empty, empty
    wdev = warp_device(device)
    grid = _grids.get(wdev)
    if grid is None:
        grid = _grids[wdev] = wp.HashGrid(_GRID_DIM, _GRID_DIM, _GRID_DIM, device=wdev)
    wq = wp.from_torch(q, dtype=wp.vec3)
    wpnt = wq if self_search else wp.from_torch(p, dtype=wp.vec3)
    grid.build(wpnt, float(radius))
    counts = torch.zeros(n, dtype=torch.int32, device=device)
    wp.launch(_count, n, inputs=[grid.id, wq, wpnt, float(radius), int(self_search)], outputs=[wp.from_torch(counts)], device=wdev)
    offsets = torch.cumsum(counts, 0, dtype=torch.int32) - counts
    total = int(counts.sum())
    recv = torch.empty(total, dtype=torch.int32, device=device)
    send = torch.empty(total, dtype=torch.int32, device=device)
    if total:
        wp.launch(_fill, n, inputs=[grid.id, wq, wpnt, float(radius), int(self_search), wp.from_torch(offsets)],
                  outputs=[wp.from_torch(recv), wp.from_torch(send)], device=wdev)
    # A canonical order (by receiver, then sender) makes graphs independent of the grid's cell layout.
    recv, send = recv.long(), send.long()
    order = torch.argsort(recv * p.shape[0] + send)
    return recv[order], send[order]
