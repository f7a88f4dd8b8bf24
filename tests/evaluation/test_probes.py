"""The free-fall probe tells a simulator that knows gravity from one that does not."""

import numpy as np
import torch

from fluidmanip.experiments.probes import free_fall
from fluidmanip.models.mlp import Normalizer
from fluidmanip.simulator import GraphSettings, LearnedSimulator


class _Const(torch.nn.Module):
    """Predicts one constant acceleration (m / frame^2) for every particle."""

    def __init__(self, a):
        super().__init__()
        self.target = Normalizer(3)
        self.target.set(torch.tensor(a), torch.ones(3))
        self.w = torch.nn.Parameter(torch.zeros(()))

    def forward(self, g):
        return torch.zeros((g.num_liquid, 3)) * self.w


def test_free_fall_probe():
    settings = GraphSettings(r_liquid=0.01, r_object=0.014, mesh_nodes=False)
    exact = LearnedSimulator(_Const([0.0, 0.0, -9.81 / 3600]), settings)
    r = free_fall(exact, 0.006)
    assert abs(r["acceleration_over_g"] - 1.0) < 1e-3 and abs(r["speed"] / r["speed_truth"] - 1.0) < 1e-3
    assert abs(r["size_change"]) < 1e-3  # float32 positions 3 m up
    given = LearnedSimulator(_Const([0.0, 0.0, 0.0]), GraphSettings(**{**settings.__dict__, "gravity": (0.0, 0.0, -9.81 / 3600)}))
    assert abs(free_fall(given, 0.006)["acceleration_over_g"] - 1.0) < 1e-3
    floating = LearnedSimulator(_Const([0.0, 0.0, 0.0]), settings)
    assert abs(free_fall(floating, 0.006)["acceleration_over_g"]) < 1e-3
