"""Semi-implicit Euler with a unit time step (one frame), and its exact inverse.

``v[t+1] = v[t] + a[t]``, ``x[t+1] = x[t] + v[t+1]`` with ``v[t] = x[t] - x[t-1]``: accelerations are
second differences of positions in metres per frame squared. The network predicts ``a``; training
targets come from :func:`acceleration`, so integrating a target reproduces the data exactly
(up to rounding).
"""

from __future__ import annotations


def next_position(x, x_prev, a):
    """``x[t+1]`` from ``x[t]``, ``x[t-1]`` and ``a[t]`` (arrays or tensors ``[N, 3]``)."""
    return x + (x - x_prev) + a


def acceleration(x_next, x, x_prev):
    """The ``a[t]`` that :func:`next_position` turns into ``x_next``."""
    return x_next - 2.0 * x + x_prev
