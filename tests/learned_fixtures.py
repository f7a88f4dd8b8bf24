"""A tiny scene file and dataset shared by the learned-simulator tests (box container, file meshes)."""

from pathlib import Path

import trimesh
import yaml


def write_tiny_scene(d: Path, frames: int = 30, particles: int = 250) -> Path:
    outer = trimesh.creation.box([0.1, 0.1, 0.1])
    outer.apply_translation([0, 0, 0.05])
    inner = trimesh.creation.box([0.092, 0.092, 0.1])
    inner.apply_translation([0, 0, 0.054])
    trimesh.boolean.difference([outer, inner], engine="manifold").export(d / "box.stl")
    floor = trimesh.creation.box([0.5, 0.5, 0.02])
    floor.apply_translation([0, 0, -0.01])
    floor.export(d / "slab.obj")
    cfg = {
        "name": "tiny", "frames": frames, "settle_frames": 5,
        "objects": [
            {"name": "floor", "mesh": str(d / "slab.obj"), "plane": True},
            {"name": "box", "mesh": str(d / "box.stl"), "kinematic": True, "position": [0, 0, 0.02],
             "motion": {"type": "velocities", "linear": [[0, [0.3, 0, 0]], [15, [-0.3, 0, 0]]], "smoothing": 5}},
        ],
        "liquid": [{"container": "box", "particles": particles}],
    }
    path = d / "tiny.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def small_config(tiny_dataset, out, **kw):
    """A training config of a few steps of a tiny model on the tiny dataset."""
    from fluidmanip.training.train_config import TrainConfig

    base = dict(train=(str(tiny_dataset),), valid=str(tiny_dataset), out=str(out), latent=16, processor_steps=2,
                steps=8, batch_size=2, stats_samples=8, checkpoint_every=4, valid_every=4, valid_windows=2,
                valid_rollout_frames=12, log_every=2)
    base.update(kw)
    return TrainConfig(**base)


def counting_optimizer_steps(monkeypatch) -> list:
    """Record every Adam step taken from now on (one entry per call)."""
    import torch

    calls = []
    real = torch.optim.Adam.step

    def step(self, *args, **kwargs):
        calls.append(1)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(torch.optim.Adam, "step", step)
    return calls


class EpisodeLengths:
    """The parts of an EpisodeSet that window sampling reads: episode lengths."""

    def __init__(self, lengths):
        self.lengths = lengths

    def __len__(self):
        return len(self.lengths)

    def frames(self, i):
        return self.lengths[i]


def swap_two_moments(path) -> None:
    """Swap the Adam moments of two parameters of different shapes in the checkpoint at ``path``, as a checkpoint
    whose parameters were registered in another order holds them."""
    import torch

    from fluidmanip import checkpoint as checkpoints

    ck = checkpoints.load(path)
    state = ck["optimizer"]["state"]
    shapes = {i: tuple(s["exp_avg"].shape) for i, s in state.items()}
    i, j = next((i, j) for i in shapes for j in shapes if shapes[i] != shapes[j])
    state[i], state[j] = state[j], state[i]
    torch.save(ck, path)


def truth_oracle(truth, start, gravity):
    """A network that returns the ground truth's normalized acceleration minus ``gravity``, one frame per call
    (consecutive frames from ``start``): a learned simulator built on it reproduces ``truth``."""
    import torch

    from fluidmanip.integrator import acceleration
    from fluidmanip.models.mlp import Normalizer

    class _Oracle(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.truth, self.t, self.g = torch.as_tensor(truth, dtype=torch.float64), start, torch.as_tensor(gravity)
            self.target = Normalizer(3)
            self.target.set(torch.tensor([1e-5, -2e-5, 3e-3]), torch.tensor([2e-4, 3e-4, 5e-4]))

        def forward(self, g):
            a = acceleration(self.truth[self.t + 1], self.truth[self.t], self.truth[self.t - 1]) - self.g
            self.t += 1
            return self.target(a.float())

    return _Oracle()
