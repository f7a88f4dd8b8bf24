"""Teacher-forced one-step predictions: every frame is one learned step from the true history."""

import h5py
import numpy as np
import torch

from fluidmanip.data.episodes import EpisodeFile
from fluidmanip.models.mlp import Normalizer
from fluidmanip.rollout import one_step, rollout, rollout_file
from fluidmanip.simulator import GraphSettings, LearnedSimulator


class Coast(torch.nn.Module):
    """Predicts zero acceleration: each step keeps the last velocity."""

    def __init__(self):
        super().__init__()
        self.target = Normalizer(3)
        self.target.set(torch.zeros(3), torch.full((3,), 1e-4))
        self.w = torch.nn.Parameter(torch.zeros(()))

    def forward(self, g):
        return self.target(torch.zeros((g.num_liquid, 3))) + 0.0 * self.w


def test_one_step_starts_every_frame_from_the_truth(tiny_dataset, tmp_path):
    with EpisodeFile(tiny_dataset) as ef:
        ep = ef.load(0)
    sim = LearnedSimulator(Coast(), GraphSettings(0.009, 0.0144))
    sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects])
    x = ep.positions
    forced = one_step(sim, x, ep.poses)
    np.testing.assert_allclose(forced[6:], 2 * x[5:-1] - x[4:-2], atol=1e-6)  # constant-velocity step from the truth
    np.testing.assert_array_equal(forced[:6], x[:6])
    free, _ = rollout(sim, x, ep.poses)
    assert np.abs(free[-1] - x[-1]).max() > 2 * np.abs(forced[-1] - x[-1]).max()  # a rollout's error accumulates
    out = rollout_file(sim, tiny_dataset, tmp_path / "forced.h5", teacher_forced=True, progress=False)
    with h5py.File(out, "r") as f:
        g = f["episodes"][sorted(f["episodes"])[0]]
        assert bool(g.attrs["teacher_forced"]) and np.allclose(g["predicted"][()], forced)
