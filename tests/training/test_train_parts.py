"""The training loop's parts, each by hand and without a training run: the learning-rate schedule, the graph
settings and network sizes a config implies, window sampling, pushforward inputs, the loss and the resume checks.
(The loop itself is run by test_resume_fast.py and test_learned_simulator.py.)"""

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from fluidmanip.errors import ConfigError
from fluidmanip.graph.build import HISTORY, lattice_density
from fluidmanip.integrator import next_position
from fluidmanip.models.mlp import Normalizer
from fluidmanip.training import train as T
from fluidmanip.training.train_config import TrainConfig
from learned_fixtures import EpisodeLengths

G = (0.0, 0.0, -0.0027)


def cfg(**kw):
    return TrainConfig(train=("x.h5",), **kw)


def test_learning_rate_decays_exponentially_from_init_to_final():
    c = cfg(lr_init=1e-3, lr_final=1e-5, steps=100)
    assert T.learning_rate(c, 0) == pytest.approx(1e-3, rel=1e-12)
    assert T.learning_rate(c, 50) == pytest.approx(1e-4, rel=1e-12)  # the geometric mean halfway
    assert T.learning_rate(c, 25) == pytest.approx(1e-3 * 0.01 ** 0.25, rel=1e-12)
    assert T.learning_rate(c, 100) == pytest.approx(1e-5, rel=1e-12)
    assert T.learning_rate(c, 400) == pytest.approx(1e-5, rel=1e-12)  # held at the end, never below


def test_settings_scale_the_radii_by_the_spacing_and_carry_every_option():
    s = T.settings_for(cfg(r_liquid=2.0, r_object=3.0), 0.005)
    assert s.r_liquid == pytest.approx(0.010) and s.r_object == pytest.approx(0.015)
    assert (s.surface_velocity, s.invariant, s.contact_growth, s.gravity, s.density_rest, s.signed_walls,
            s.floor_catch, s.acceleration_lags) == (False, False, False, None, None, False, False, None)
    assert s.mesh_nodes and s.kind != "baseline"
    s = T.settings_for(cfg(invariant_features=True, contact_growth=True, gravity_given=True, density_feature=True,
                           signed_walls=True, floor_catch=True, acceleration_lags=2), 0.005, G)
    assert (s.surface_velocity, s.invariant, s.contact_growth, s.gravity, s.signed_walls, s.floor_catch,
            s.acceleration_lags) == (True, True, True, G, True, True, 2)
    assert s.density_rest == pytest.approx(lattice_density(1.8))
    assert T.settings_for(cfg(surface_velocity=True), 0.005).surface_velocity
    assert T.settings_for(cfg(), 0.005, G).gravity is None  # the data's gravity is used only when given
    assert not T.settings_for(cfg(model="ablated"), 0.005).mesh_nodes  # the variant's own graph settings
    assert T.settings_for(cfg(model="gns"), 0.005).kind == "baseline"


@pytest.mark.parametrize("option", ["invariant_features", "contact_growth", "density_feature", "signed_walls",
                                    "linear_skip", "floor_catch"])
def test_full_model_options_are_refused_for_a_baseline(option):
    with pytest.raises(ConfigError, match="apply to the full and ablated models, not 'gns'"):
        T.settings_for(cfg(model="gns", **{option: True}), 0.005)


def test_given_gravity_needs_the_data_gravity():
    with pytest.raises(ConfigError, match="gravity_given needs the data's gravity"):
        T.settings_for(cfg(gravity_given=True), 0.005)


def test_model_sizes_follow_the_features():
    def args(**kw):
        c = cfg(latent=24, processor_steps=3, mlp_layers=1, **kw)
        return T.model_args_for(c, T.settings_for(c, 0.005, G))

    assert args() == {"latent": 24, "steps": 3, "layers": 1, "ol_dim": 8}
    assert args(surface_velocity=True)["ol_dim"] == 11
    assert args(signed_walls=True)["ol_dim"] == 9
    assert args(invariant_features=True) == {"latent": 24, "steps": 3, "layers": 1, "ol_dim": 11,
                                             "liquid_dim": 3 * (HISTORY - 1), "ll_dim": 7}
    assert args(invariant_features=True, acceleration_lags=1)["liquid_dim"] == 3
    assert args(invariant_features=True, acceleration_lags=0)["liquid_dim"] == 0
    assert args(invariant_features=True, density_feature=True)["liquid_dim"] == 3 * (HISTORY - 1) + 1
    assert args(density_feature=True)["liquid_dim"] == 3 * HISTORY + 1  # absolute velocities and the density
    assert args(linear_skip=True)["linear_skip"] is True
    assert args(invariant_features=True, gravity_given=True, pairwise=True)["pairwise"] is True
    assert "wall_force" not in args(invariant_features=True, gravity_given=True, pairwise=True)
    assert args(invariant_features=True, gravity_given=True, pairwise=True, signed_walls=True,
                wall_force="normal")["wall_force"] == "normal"
    pw = dict(invariant_features=True, gravity_given=True, pairwise=True)
    assert "head_scaled" not in args(**pw, head_feature=True)
    assert args(**pw, head_feature=True, head_scaled=True)["head_scaled"] is True
    # the model reads the head off the last liquid column: build_graph appends it after the density
    assert args(**pw, head_feature=True, head_scaled=True, density_feature=True)["liquid_dim"] == 3 * (HISTORY - 1) + 2


def test_acceleration_skip_counts_the_lags_and_needs_them():
    def args(**kw):
        c = cfg(latent=24, processor_steps=3, mlp_layers=1, invariant_features=True, gravity_given=True, **kw)
        return T.model_args_for(c, T.settings_for(c, 0.005, G))

    assert "acceleration_skip" not in args()
    assert args(acceleration_skip=True)["acceleration_skip"] == HISTORY - 1
    assert args(acceleration_skip=True, acceleration_lags=2, density_feature=True)["acceleration_skip"] == 2
    with pytest.raises(ValueError, match="acceleration_skip reads the acceleration lags"):
        cfg(acceleration_skip=True)
    with pytest.raises(ValueError, match="leave acceleration_lags above 0"):
        cfg(invariant_features=True, acceleration_skip=True, acceleration_lags=0)
    assert "acceleration_skip_init" not in args(acceleration_skip=True)
    assert args(acceleration_skip=True, acceleration_skip_init=1.0)["acceleration_skip_init"] == 1.0
    with pytest.raises(ValueError, match="set acceleration_skip: true"):
        cfg(invariant_features=True, acceleration_skip_init=1.0)


def test_acceleration_skip_clip_in_g_gate_and_bounded_drag_need_their_parts():
    def args(**kw):
        c = cfg(latent=24, processor_steps=3, mlp_layers=1, invariant_features=True, gravity_given=True,
                acceleration_skip=True, **kw)
        return T.model_args_for(c, T.settings_for(c, 0.005, G))

    assert "acceleration_skip_clip" not in args() and "bounded_drag" not in args()
    g_frame = float(np.linalg.norm(T.settings_for(cfg(gravity_given=True), 0.005, G).gravity))
    assert g_frame > 0
    assert args(acceleration_skip_clip=1.5)["acceleration_skip_clip"] == pytest.approx(1.5 * g_frame)
    with pytest.raises(ValueError, match="set acceleration_skip: true and gravity_given: true"):
        cfg(invariant_features=True, gravity_given=True, acceleration_skip_clip=1.5)
    with pytest.raises(ValueError, match="acceleration_skip_clip must be a finite number >= 0"):
        cfg(invariant_features=True, gravity_given=True, acceleration_skip=True, acceleration_skip_clip=-1.0)
    with pytest.raises(ValueError, match="set wall_force: normal"):
        cfg(invariant_features=True, gravity_given=True, pairwise=True, bounded_drag=True)
    assert args(pairwise=True, signed_walls=True, wall_force="normal", bounded_drag=True)["bounded_drag"] is True
    with pytest.raises(ValueError, match="compression must be a finite number >= 0 and <= 0.5"):
        cfg(compression=0.6)
    assert args(acceleration_skip_smooth=True)["acceleration_skip_smooth"] is True
    with pytest.raises(ValueError, match="acceleration_skip_smooth smooths the lags"):
        cfg(invariant_features=True, gravity_given=True, acceleration_skip_smooth=True)
    assert args(pairwise=True, signed_walls=True, wall_force="coulomb", wall_barrier=True)["wall_barrier"] is True
    with pytest.raises(ValueError, match="wall_barrier pushes along the normal"):
        cfg(invariant_features=True, gravity_given=True, pairwise=True, wall_barrier=True)
    with pytest.raises(ValueError, match="lag_offset is given in units of gravity"):
        cfg(lag_offset=0.3)
    with pytest.raises(ValueError, match="lag_offset must be a finite number >= 0"):
        cfg(gravity_given=True, lag_offset=-0.1)
    assert "acceleration_skip_gate" not in args() and args(acceleration_skip_gate=True)["acceleration_skip_gate"] is True
    with pytest.raises(ValueError, match="acceleration_skip_gate gates acceleration_skip"):
        cfg(invariant_features=True, gravity_given=True, acceleration_skip_gate=True)


def test_head_scaled_needs_pairwise_and_the_head_feature():
    for kw in ({"pairwise": True}, {"head_feature": True}):
        with pytest.raises(ValueError, match="set pairwise: true and head_feature: true"):
            cfg(invariant_features=True, gravity_given=True, head_scaled=True, **kw)


def test_normal_walls_need_pairwise_and_signed_walls():
    with pytest.raises(ValueError, match="set pairwise: true and signed_walls: true"):
        cfg(invariant_features=True, gravity_given=True, pairwise=True, wall_force="normal")
    with pytest.raises(ValueError, match="wall_force must be 'free', 'normal' or 'coulomb'"):
        cfg(wall_force="sticky")


def test_sampled_windows_leave_room_for_history_target_and_unroll():
    rng = np.random.default_rng(0)
    eps = EpisodeLengths([12, 40])
    seen = {"i": set(), "t": set(), "u": set()}
    for _ in range(3000):
        i, t, u = T.sample_window(eps, rng, 3)
        assert HISTORY <= t <= eps.frames(i) - 2 - u  # frames t-H .. t in, t+u+1 the target
        seen["i"].add(i), seen["t"].add((i, t)), seen["u"].add(u)
    assert seen["i"] == {0, 1} and seen["u"] == {0, 1, 2, 3}
    assert (0, HISTORY) in seen["t"] and (1, 38) in seen["t"] and (0, 10) in seen["t"]  # both ends reached
    for _ in range(200):
        assert T.sample_window(eps, rng, 0)[2] == 0
    short = EpisodeLengths([HISTORY + 2])  # room for no unroll: it falls back to a plain window
    for _ in range(50):
        assert T.sample_window(short, rng, 3) == (0, HISTORY, 0)


class _Coast(torch.nn.Module):
    """Predicts a constant acceleration ``acc`` (m / frame^2) through its target normalizer."""

    def __init__(self, acc):
        super().__init__()
        self.target = Normalizer(3)
        self.target.set(torch.tensor([1e-4, -2e-4, 3e-4]), torch.tensor([2e-3, 3e-3, 4e-3]))
        self.acc = torch.tensor(acc)
        self.w = torch.nn.Parameter(torch.zeros(()))

    def forward(self, g):
        return self.target(self.acc.expand(g.num_liquid, 3)) + 0.0 * self.w


@pytest.fixture(scope="module")
def episodes(tiny_dataset):
    from fluidmanip.data.windows import EpisodeSet

    return EpisodeSet([tiny_dataset])


def test_pushforward_inputs_are_the_models_own_steps_and_the_target_undoes_their_drift(episodes):
    c = cfg()
    settings = T.settings_for(c, episodes.spacing)
    gen = torch.Generator().manual_seed(0)
    x0, p0, a0 = T.unrolled_inputs(_Coast([0.0, 0.0, 0.0]), episodes, settings, 0, 8, 0, 0.0, gen)
    w = episodes.window(0, 8)
    torch.testing.assert_close(x0, w.positions[:-1])  # no noise, no unroll: the window's own inputs
    torch.testing.assert_close(p0, w.poses)
    torch.testing.assert_close(next_position(x0[-1], x0[-2], a0), w.positions[-1], atol=1e-7, rtol=0)
    acc = [0.0, 0.0, -1e-3]
    model = _Coast(acc)
    x, poses, a = T.unrolled_inputs(model, episodes, settings, 0, 8, 2, 0.0, gen)
    truth = episodes.positions[0]
    assert x.shape == x0.shape and poses.shape == w.poses.shape
    torch.testing.assert_close(poses, episodes.poses[0][8 - HISTORY + 3:8 + 4])  # frames shifted by the unroll
    torch.testing.assert_close(x[:-2], truth[8 - HISTORY + 2:9])  # the true frames up to t ...
    one = next_position(truth[8], truth[7], torch.tensor(acc))  # ... then the model's two steps
    torch.testing.assert_close(x[-2], one, atol=1e-6, rtol=0)
    torch.testing.assert_close(x[-1], next_position(one, truth[8], torch.tensor(acc)), atol=1e-6, rtol=0)
    torch.testing.assert_close(next_position(x[-1], x[-2], a), truth[11], atol=1e-6, rtol=0)  # the target lands on t+u+1


def test_loss_is_the_squared_error_of_normalized_accelerations_without_the_given_gravity(episodes):
    gen = torch.Generator().manual_seed(0)
    windows = [(0, 8), (1, 12)]
    for given in (False, True):
        c = cfg(gravity_given=given)
        settings = T.settings_for(c, episodes.spacing, episodes.gravity_frame)
        model = _Coast([0.001, 0.0, -0.002])
        want = []
        for i, t in windows:
            x = episodes.positions[i]
            a = x[t + 1] - 2 * x[t] + x[t - 1]
            if given:
                a = a - torch.tensor(episodes.gravity_frame, dtype=a.dtype)
            want.append((model.target(model.acc.expand_as(a)) - model.target(a)) ** 2)
        want = torch.cat(want).mean()
        got = T.batch_loss(model, episodes, settings, 0.0, windows, gen)
        torch.testing.assert_close(got, want, rtol=1e-5, atol=0)
        # The Huber loss equals the squared error below its switch point and grows linearly past it.
        torch.testing.assert_close(T.batch_loss(model, episodes, settings, 0.0, windows, gen, loss="huber", huber_delta=1e6),
                                   want, rtol=1e-5, atol=0)
        small = T.batch_loss(model, episodes, settings, 0.0, windows, gen, loss="huber", huber_delta=1e-3)
        assert float(small.detach()) < float(want.detach())


def _ckpt(**over):
    from fluidmanip.typed_config import to_dict

    c = cfg(steps=10)
    saved = dict(to_dict(c), latent=16, steps=99, out="elsewhere")  # steps and out may change on a resume
    base = {"variant": "full", "model_args": {"latent": 8}, "graph": {"r_liquid": 0.01}, "config": saved,
            "optimizer": {}, "step": 5, "rng": [{}]}
    base.update(over)
    return c, base


def test_resume_checks_name_what_differs():
    path = Path("run/checkpoint.pt")
    c, ck = _ckpt()
    T._check_resumable(path, ck, c, {"latent": 8}, {"r_liquid": 0.01}, 1)
    with pytest.raises(ConfigError, match=r"trained with model 'gns' \(now 'full'\)"):
        T._check_resumable(path, dict(ck, variant="gns"), c, {"latent": 8}, {"r_liquid": 0.01}, 1)
    with pytest.raises(ConfigError, match=r"latent 8 \(now 16\) \(config keys that differ: latent\);"):
        T._check_resumable(path, ck, c, {"latent": 16}, {"r_liquid": 0.01}, 1)
    with pytest.raises(ConfigError, match=r"r_liquid 0.01 \(now 0.02\)") as err:
        T._check_resumable(path, ck, c, {"latent": 8}, {"r_liquid": 0.02}, 1)
    assert "resume with the run's own settings (run/config.yaml) or start a new run in another out" in str(err.value)
    # A setting on one side only counts; differences are joined by "; " and at most four are named.
    with pytest.raises(ConfigError, match=r"with floor_catch True \(now None\); r_liquid 0.01 \(now 0.02\) \("):
        T._check_resumable(path, dict(ck, graph={"r_liquid": 0.01, "floor_catch": True}), c, {"latent": 8},
                           {"r_liquid": 0.02}, 1)
    many = {f"k{i}": i for i in range(5)}
    with pytest.raises(ConfigError) as err:
        T._check_resumable(path, dict(ck, graph=many), c, {"latent": 8}, {}, 1)
    assert "k3 3 (now None)" in str(err.value) and "k4" not in str(err.value)
    # With the same saved config no config keys are named; without one, every key is.
    from fluidmanip.typed_config import to_dict

    with pytest.raises(ConfigError) as err:
        T._check_resumable(path, dict(ck, config=to_dict(c)), c, {"latent": 16}, {"r_liquid": 0.01}, 1)
    assert "latent 8 (now 16); resume with" in str(err.value)
    with pytest.raises(ConfigError, match=r"latent 8 \(now 16\) \(config keys that differ: train, "):
        T._check_resumable(path, {k: v for k, v in ck.items() if k != "config"}, c, {"latent": 16}, {"r_liquid": 0.01}, 1)
    T._check_resumable(path, dict(ck, graph={"g": (1.0, 2.0)}), c, {"latent": 8}, {"g": [1.0, 2.0]}, 1)  # tuple == list
    for key in ("optimizer", "step", "rng"):
        short = {k: v for k, v in ck.items() if k != key}
        with pytest.raises(ConfigError, match=f"holds no '{key}'"):
            T._check_resumable(path, short, c, {"latent": 8}, {"r_liquid": 0.01}, 1)
    with pytest.raises(ConfigError, match=r"written by 1 process\(es\), this run has 2; resume with the same number of processes"):
        T._check_resumable(path, ck, c, {"latent": 8}, {"r_liquid": 0.01}, 2)
    with pytest.raises(ConfigError, match="is at step 11, past steps = 10"):
        T._check_resumable(path, dict(ck, step=11), c, {"latent": 8}, {"r_liquid": 0.01}, 1)
    T._check_resumable(path, dict(ck, step=10), c, {"latent": 8}, {"r_liquid": 0.01}, 1)  # at the end: nothing to do
