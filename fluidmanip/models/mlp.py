"""Building blocks: MLPs, edge MLPs with a split first layer, and feature normalizers."""

from __future__ import annotations

import torch
from torch import nn


class MLP(nn.Module):
    """``layers`` hidden layers of ``hidden`` units with ReLU, a linear output, and LayerNorm on it when ``norm``."""

    def __init__(self, d_in: int, d_out: int, hidden: int = 128, layers: int = 2, norm: bool = True):
        super().__init__()
        dims = [d_in] + [hidden] * layers
        mods: list[nn.Module] = []
        for a, b in zip(dims[:-1], dims[1:]):
            mods += [nn.Linear(a, b), nn.ReLU()]
        mods.append(nn.Linear(dims[-1], d_out))
        if norm:
            mods.append(nn.LayerNorm(d_out))
        self.net = nn.Sequential(*mods)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class EdgeMLP(nn.Module):
    """``MLP([e, v_recv, v_send])`` computed without building the concatenation per edge.

    The first layer ``W [e; v_r; v_s] + b`` equals ``W_e e + (W_r v_r)[recv] + (W_s v_s)[send] + b``:
    projecting node latents once per node and gathering the projections to edges does the same
    arithmetic as the concatenated form with far fewer multiplications when edges outnumber nodes.
    ``split=False`` runs the concatenated form (identical output; kept for the benchmark).
    Gathers use :func:`torch.index_select`, whose backward is one ``index_add``; ``x[idx]`` would back-propagate
    through an accumulating ``index_put`` that is about twice as slow on CPU (``gather="index"`` keeps that
    form for the benchmark's before/after rows).
    """

    gather = "select"

    def __init__(self, d_edge: int, d_recv: int, d_send: int, d_out: int, hidden: int = 128, layers: int = 2,
                 split: bool = True):
        super().__init__()
        self.split = split
        self.first = nn.Linear(d_edge + d_recv + d_send, hidden)
        self.d = (d_edge, d_recv, d_send)
        rest: list[nn.Module] = [nn.ReLU()]
        for _ in range(layers - 1):
            rest += [nn.Linear(hidden, hidden), nn.ReLU()]
        rest += [nn.Linear(hidden, d_out), nn.LayerNorm(d_out)]
        self.rest = nn.Sequential(*rest)

    def forward(self, e: torch.Tensor, v_recv: torch.Tensor, v_send: torch.Tensor, recv: torch.Tensor,
                send: torch.Tensor) -> torch.Tensor:
        if self.split:
            de, dr, _ = self.d
            w = self.first.weight
            h = torch.nn.functional.linear(e, w[:, :de], self.first.bias)
            h = h + _gather(torch.nn.functional.linear(v_recv, w[:, de:de + dr]), recv, self.gather)
            h = h + _gather(torch.nn.functional.linear(v_send, w[:, de + dr:]), send, self.gather)
        else:
            h = self.first(torch.cat([e, _gather(v_recv, recv, self.gather), _gather(v_send, send, self.gather)], -1))
        return self.rest(h)


def _gather(x: torch.Tensor, index: torch.Tensor, how: str) -> torch.Tensor:
    return torch.index_select(x, 0, index) if how == "select" else x[index]


class Normalizer(nn.Module):
    """``(x - mean) / std`` with statistics stored as buffers (saved with the model).

    ``std`` is floored at ``eps`` so constant features (a one-hot that never changes) pass through centred.
    """

    def __init__(self, dim: int, eps: float = 1e-8):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))
        self.eps = eps

    def set(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        self.mean.copy_(torch.as_tensor(mean, dtype=self.mean.dtype))
        self.std.copy_(torch.as_tensor(std, dtype=self.std.dtype).clamp_min(self.eps))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def inverse(self, y: torch.Tensor) -> torch.Tensor:
        return y * self.std + self.mean


def scatter_sum(src: torch.Tensor, index: torch.Tensor, size: int) -> torch.Tensor:
    """Sum rows of ``src`` ``[E, D]`` into ``[size, D]`` at ``index`` ``[E]``."""
    out = src.new_zeros((size, src.shape[1]))
    return out.index_add_(0, index, src)
