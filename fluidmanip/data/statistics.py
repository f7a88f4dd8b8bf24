"""Normalization statistics of graph features and target accelerations, from training windows."""

from __future__ import annotations

import numpy as np
import torch

from fluidmanip.data.windows import EpisodeSet, noisy_inputs


class RunningMoments:
    """Mean and standard deviation accumulated over batches of rows (float64)."""

    def __init__(self, dim: int):
        self.n = 0
        self.s = np.zeros(dim)
        self.s2 = np.zeros(dim)

    def add(self, x: torch.Tensor) -> None:
        x = x.detach().double().cpu().numpy().reshape(-1, self.s.shape[0])
        self.n += x.shape[0]
        self.s += x.sum(0)
        self.s2 += (x * x).sum(0)

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        if self.n == 0:
            return np.zeros_like(self.s), np.ones_like(self.s)
        mean = self.s / self.n
        return mean, np.sqrt(np.maximum(self.s2 / self.n - mean * mean, 0.0))


@torch.no_grad()
def fit_normalizers(model, episodes: EpisodeSet, make_graph, noise_std: float, samples: int, seed: int = 0,
                    target_shift=None, noise_correction: float = 0.0, drift_std: float = 0.0,
                    compression: float = 0.0, spacing: float = 0.0, lag_offset_std: float = 0.0,
                    intrusion: float = 0.0, band: float = 0.0, restore_pole: float | None = None,
                    intrusion_ramp: int = 0, drift_walls: bool = False, drift_correction: float = 1.0) -> dict:
    """Set ``model.in_norm[*]`` and ``model.target`` from ``samples`` random noisy windows.

    ``make_graph(positions, poses, meshes)`` builds a graph the way the model will see it;
    ``noise_correction``, ``drift_std``, ``compression``, ``spacing``, ``lag_offset_std``, ``intrusion``, ``band``, ``restore_pole``, ``intrusion_ramp``, ``drift_walls`` and ``drift_correction`` are
    :func:`noisy_inputs`' ``correction`` and its namesakes; ``target_shift`` ``[3]`` (e.g. the given gravity) is subtracted from the target accelerations.
    Returns the statistics as plain lists (for logs).
    """
    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)
    keys = list(model.in_norm.keys())
    moments = {k: RunningMoments(model.in_norm[k].mean.shape[0]) for k in keys}
    target = RunningMoments(3)
    for _ in range(samples):
        w = episodes.window(*episodes.sample(rng))
        x, a = noisy_inputs(w, noise_std, gen, noise_correction, drift_std, compression, spacing, lag_offset_std,
                            intrusion, band, restore_pole, intrusion_ramp, drift_walls, drift_correction)
        g = make_graph(x, w.poses, w.meshes)
        for k, feats in model.normalizer_inputs(g).items():
            moments[k].add(feats)
        target.add(a if target_shift is None else a - torch.as_tensor(target_shift, dtype=a.dtype, device=a.device))
    out = {}
    for k in keys:
        mean, std = moments[k].result()
        model.in_norm[k].set(torch.tensor(mean), torch.tensor(std))
        out[k] = {"mean": mean.tolist(), "std": std.tolist()}
    mean, std = target.result()
    model.target.set(torch.tensor(mean), torch.tensor(std))
    out["target"] = {"mean": mean.tolist(), "std": std.tolist()}
    return out
