"""The head feature (the liquid above each particle, graph.build.liquid_head): a resting lattice reads its depth
in layers, the feature ignores translations and turns about the vertical, changes continuously, and is the last
liquid feature when a config asks for it."""

import numpy as np
import pytest
import torch

from fluidmanip.graph.build import SceneMeshes, build_graph, lattice_column, liquid_head
from fluidmanip.training import train as T
from fluidmanip.training.train_config import TrainConfig

S = 0.006
DOWN = torch.tensor([0.0, 0.0, -0.0027], dtype=torch.float64)


def _lattice(n=6):
    g = torch.arange(n, dtype=torch.float64)
    return torch.stack(torch.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) * S


def test_a_resting_lattice_reads_its_depth_in_layers():
    h = liquid_head(_lattice(), DOWN, 1.5 * S, lattice_column(1.5)).reshape(6, 6, 6)
    np.testing.assert_allclose(h[2, 3, :].numpy(), [5, 4, 3, 2, 1, 0], atol=1e-12)  # an interior column
    assert (h[0, 0, :-1] < h[2, 3, :-1]).all()  # a corner column has fewer neighbours across
    assert lattice_column(1.5) == pytest.approx(1 + 4 * (1 - 1 / 2.25) ** 2 + 4 * (1 - 2 / 2.25) ** 2)
    # Gravity along +x: "above" is then -x.
    hx = liquid_head(_lattice(), torch.tensor([0.0027, 0, 0], dtype=torch.float64), 1.5 * S, lattice_column(1.5)).reshape(6, 6, 6)
    np.testing.assert_allclose(hx[:, 2, 3].numpy(), [0, 1, 2, 3, 4, 5], atol=1e-12)


def _head_by_hand(x, up, radius):
    """The head of every particle, pair by pair."""
    x = x.numpy()
    out = np.zeros(len(x))
    for i in range(len(x)):
        for j in range(len(x)):
            d = x[j] - x[i]
            dz = float(d @ up)
            r2 = (float(d @ d) - dz * dz) / radius**2
            out[i] += max(1.0 - r2, 0.0) ** 2 * min(max(dz / (0.5 * radius), 0.0), 1.0)
    return out


def test_every_particles_head_is_the_sum_over_the_particles_above_it(rng):
    x = torch.tensor(rng.uniform(-2 * S, 2 * S, (40, 3)))
    x[0] = torch.tensor([0.0, 0.0, -2.5 * S], dtype=torch.float64)  # the first particle, under the others
    got = liquid_head(x, DOWN, 1.5 * S, 2.0)
    np.testing.assert_allclose(got.numpy(), _head_by_hand(x, np.array([0.0, 0.0, 1.0]), 1.5 * S) / 2.0, atol=1e-12)
    assert got[0] > 1.0 and (got > 0).sum() > 20


@pytest.mark.parametrize("radius, first", [(2.0, 1.0), (3.0, 2.0 / 3.0)])
def test_wider_columns_weigh_the_first_layer_by_the_ramp(radius, first):
    g = torch.arange(9, dtype=torch.float64)
    x = torch.stack(torch.meshgrid(g, g, g[:5], indexing="ij"), -1).reshape(-1, 3) * S
    h = liquid_head(x, DOWN, radius * S, lattice_column(radius)).reshape(9, 9, 5)
    np.testing.assert_allclose(h[4, 4, :].numpy(), [first + 3, first + 2, first + 1, first, 0.0], atol=1e-12)


def test_head_ignores_translation_and_turns_about_the_vertical_and_is_continuous(rng):
    x = _lattice() + torch.tensor(rng.normal(scale=0.1 * S, size=(216, 3)))
    h = liquid_head(x, DOWN, 1.5 * S, 2.0)
    turn = torch.tensor([[np.cos(0.7), -np.sin(0.7), 0], [np.sin(0.7), np.cos(0.7), 0], [0, 0, 1]])
    moved = x @ turn.T + torch.tensor([0.3, -1.2, 0.05], dtype=torch.float64)
    torch.testing.assert_close(liquid_head(moved, DOWN, 1.5 * S, 2.0), h, atol=1e-9, rtol=0)
    nudged = liquid_head(x + torch.tensor(rng.normal(scale=1e-7, size=(216, 3))), DOWN, 1.5 * S, 2.0)
    assert (nudged - h).abs().max() < 1e-3
    # The column search finds every pair that counts: the same sums as all N^2 pairs by hand.
    np.testing.assert_allclose(h.numpy(), _head_by_hand(x, np.array([0.0, 0.0, 1.0]), 1.5 * S) / 2.0, atol=1e-9)


def test_the_graph_appends_the_head_and_needs_gravity():
    x = _lattice(4).expand(6, 64, 3).clone()
    meshes = SceneMeshes.from_arrays([], [], dtype=torch.float64)
    poses = torch.zeros((6, 0, 7), dtype=torch.float64)
    g = build_graph(x, poses, meshes, 1.8 * S, 2.4 * S, invariant=True, gravity=DOWN, head_radius=1.5 * S,
                    head_norm=lattice_column(1.5))
    torch.testing.assert_close(g.nodes["liquid"][:, -1], liquid_head(x[-1], DOWN, 1.5 * S, lattice_column(1.5)))
    assert g.nodes["liquid"].shape[1] == 3 * 4 + 1
    with pytest.raises(ValueError, match="head_radius needs the given gravity"):
        build_graph(x, poses, meshes, 1.8 * S, 2.4 * S, head_radius=1.5 * S)


def test_the_config_option_sets_the_radius_and_the_width():
    c = TrainConfig(train=("x",), invariant_features=True, gravity_given=True, head_feature=True)
    s = T.settings_for(c, S, (0.0, 0.0, -0.0027))
    assert s.head_radius == pytest.approx(1.5 * S) and s.head_norm == pytest.approx(lattice_column(1.5))
    assert T.model_args_for(c, s)["liquid_dim"] == 3 * 4 + 1
    with pytest.raises(ValueError, match="head_feature measures along the given gravity"):
        TrainConfig(train=("x",), head_feature=True)
