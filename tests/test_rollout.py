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


class Carrier(torch.nn.Module):
    """A control-aware oracle: every particle moves by the box's displacement into the control pose.

    It reads the box's newest linear velocity from its object node (the step from the last pose to the control
    pose, :mod:`fluidmanip.graph.build`) and subtracts the particle's own last velocity (its liquid node's first
    three features), so that the integrated step is exactly the box's displacement.
    """

    def __init__(self, obj: int):
        super().__init__()
        self.obj = obj
        self.target = Normalizer(3)
        self.target.set(torch.tensor([1e-5, -2e-5, 3e-5]), torch.tensor([2e-4, 3e-4, 5e-4]))

    def forward(self, g):
        step = g.nodes["object"][self.obj, :3]
        return self.target(step[None] - g.nodes["liquid"][:, :3])


def carried_setup(tiny_dataset):
    with EpisodeFile(tiny_dataset) as ef:
        ep = ef.load(0)
    box = [o.name for o in ep.objects].index("box")
    sim = LearnedSimulator(Carrier(box), GraphSettings(0.009, 0.0144))
    sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects])
    shift = ep.poses[:, box, :3] - ep.poses[5, box, :3]  # [T, 3] the box's displacement since frame 5
    assert np.abs(np.diff(ep.poses[:, box, 0])).max() > 1e-3  # it moves several mm per frame: a lag would show
    return ep, box, sim, shift


def test_rollout_applies_each_frames_controls_at_that_frame(tiny_dataset):
    """The step into frame t sees the poses of frame t: the carried liquid follows the box without lag."""
    ep, box, sim, shift = carried_setup(tiny_dataset)
    pred, _ = rollout(sim, ep.positions, ep.poses)
    np.testing.assert_array_equal(pred[:6], ep.positions[:6])
    np.testing.assert_allclose(pred[6:], ep.positions[5][None] + shift[6:, None], atol=2e-6, rtol=0)


def test_one_step_applies_the_controls_of_the_predicted_frame(tiny_dataset):
    ep, box, sim, shift = carried_setup(tiny_dataset)
    forced = one_step(sim, ep.positions, ep.poses)
    step = ep.poses[1:, box, :3] - ep.poses[:-1, box, :3]  # step[t - 1]: the box's move into frame t
    np.testing.assert_allclose(forced[6:], ep.positions[5:-1] + step[5:, None], atol=2e-6, rtol=0)
