"""The free-fall probe tells a simulator that knows gravity from one that does not; the lone-drop probe one that
forgets a kick from one that keeps it."""

import numpy as np
import torch

from fluidmanip.experiments.probes import free_fall, lone_drop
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


class _Persist(torch.nn.Module):
    """Predicts each particle's last acceleration minus gravity again (invariant features, gravity given)."""

    def __init__(self):
        super().__init__()
        self.target = Normalizer(3)
        self.target.set(torch.zeros(3), torch.ones(3))
        self.w = torch.nn.Parameter(torch.ones(()))

    def forward(self, g):
        return g.nodes["liquid"][:, :3] * self.w


def test_lone_drop_probe():
    g = (0.0, 0.0, -9.81 / 3600)
    settings = GraphSettings(r_liquid=0.01, r_object=0.014, mesh_nodes=False, gravity=g)
    exact = lone_drop(LearnedSimulator(_Const([0.0, 0.0, 0.0]), settings), 0.006)
    # Free fall and a kick forgotten at once: the drop falls on with the kick's velocity, as the truth does.
    assert abs(exact["excess_over_g"]) < 1e-3 and abs(exact["memory"]) < 1e-3 and abs(exact["height_gain"]) < 1e-4
    invariant = GraphSettings(**{**settings.__dict__, "invariant": True, "surface_velocity": True})
    kept = lone_drop(LearnedSimulator(_Persist(), invariant), 0.006, kick=0.004, frames=30)
    assert abs(kept["excess_over_g"]) < 1e-3  # without a kick its last acceleration is g: free fall
    assert abs(kept["memory"] - 1.0) < 1e-2 and abs(kept["memory_late"] - 1.0) < 1e-2
    # 24 predicted frames at an extra 4 mm / frame^2: 0.004 * (1 + 2 + ... + 24) = 1.2 m above the truth.
    assert abs(kept["height_gain"] - 0.004 * 24 * 25 / 2) < 1e-2
    floating = lone_drop(LearnedSimulator(_Const([0.0, 0.0, 9.81 / 3600]), settings), 0.006)
    assert abs(floating["excess_over_g"] - 1.0) < 1e-3  # cancels gravity: an excess of one g
