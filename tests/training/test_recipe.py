"""Training-recipe options: pushforward unrolls, invariant features, given gravity, the contact band."""

import numpy as np
import pytest
import torch

from fluidmanip import checkpoint
from fluidmanip.data.windows import EpisodeSet, noisy_inputs
from fluidmanip.errors import ConfigError
from fluidmanip.graph.build import HISTORY
from fluidmanip.integrator import next_position
from fluidmanip.rollout import rollout
from fluidmanip.simulator import make_graph
from fluidmanip.training.train import batch_loss, model_args_for, sample_window, settings_for, train, unrolled_inputs
from fluidmanip.models.registry import build_model

from learned_fixtures import small_config


@pytest.fixture(scope="module")
def recipe_model(tiny_dataset, tmp_path_factory):
    cfg = small_config(tiny_dataset, tmp_path_factory.mktemp("recipe"), invariant_features=True, contact_growth=True,
                       gravity_given=True, density_feature=True, pushforward=2, pushforward_after=2, steps=6)
    return cfg, train(cfg, progress=False)


def test_pushforward_target_lands_on_the_truth_and_carries_no_gradient(recipe_model, tiny_dataset):
    cfg, result = recipe_model
    episodes = EpisodeSet([str(tiny_dataset)])
    settings = settings_for(cfg, episodes.spacing, episodes.gravity_frame)
    i, t, u = 0, 8, 3
    x, poses, a = unrolled_inputs(result.model, episodes, settings, i, t, u, 1e-4, torch.Generator().manual_seed(0))
    assert x.shape == (HISTORY + 1, episodes.positions[i].shape[1], 3) and not x.requires_grad
    torch.testing.assert_close(poses, episodes.poses[i][t - HISTORY + 1 + u:t + u + 2])
    # Integrating the target from the drifted state gives the true next position exactly.
    torch.testing.assert_close(next_position(x[-1], x[-2], a), episodes.positions[i][t + u + 1], atol=1e-6, rtol=0)
    # The drift is the model's own: the inputs are not the data.
    assert not torch.allclose(x[-1], episodes.positions[i][t + u])
    # Gradients flow only through the loss step: the loss equals the one-step loss on the detached inputs.
    gen_a, gen_b = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    loss = batch_loss(result.model, episodes, settings, 1e-4, [(i, t, u)], gen_a)
    x2, p2, a2 = unrolled_inputs(result.model, episodes, settings, i, t, u, 1e-4, gen_b)
    g = torch.as_tensor(settings.gravity, dtype=a2.dtype)
    manual = torch.mean((result.model(make_graph(settings, x2, p2, episodes.meshes[i])) - result.model.target(a2 - g)) ** 2)
    torch.testing.assert_close(loss, manual)


def test_unroll_zero_is_one_step_training(tiny_dataset):
    episodes = EpisodeSet([str(tiny_dataset)])
    x, poses, a = unrolled_inputs(None, episodes, None, 0, 7, 0, 1e-4, torch.Generator().manual_seed(1))
    x0, a0 = noisy_inputs(episodes.window(0, 7), 1e-4, torch.Generator().manual_seed(1))
    torch.testing.assert_close(x, x0)
    torch.testing.assert_close(a, a0)


def test_sampled_windows_leave_room_for_the_unroll(tiny_dataset):
    episodes = EpisodeSet([str(tiny_dataset)])
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(200):
        i, t, u = sample_window(episodes, rng, 3)
        assert HISTORY <= t and t + u + 1 <= episodes.frames(i) - 1
        seen.add(u)
    assert seen == {0, 1, 2, 3}


def test_recipe_checkpoint_rolls_out_with_its_options(recipe_model, tiny_dataset):
    cfg, result = recipe_model
    ck = checkpoint.load(result.checkpoint)
    assert ck["graph"]["invariant"] and ck["graph"]["contact_growth"] and ck["graph"]["surface_velocity"]
    assert ck["graph"]["gravity"][2] == pytest.approx(-9.81 / 3600.0)
    assert ck["model_args"]["liquid_dim"] == 13 and ck["model_args"]["ll_dim"] == 7
    sim, _ = checkpoint.simulator_from_checkpoint(result.checkpoint)
    from fluidmanip.data.episodes import EpisodeFile

    with EpisodeFile(tiny_dataset) as ef:
        ep = ef.load(0)
    sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects], [o.plane for o in ep.objects])
    pred, _ = rollout(sim, ep.positions, ep.poses, 12)
    assert pred.shape[0] == 12 and np.isfinite(pred).all()


def test_options_refuse_the_baselines():
    from fluidmanip.errors import ConfigError
    from fluidmanip.training.train_config import TrainConfig

    with pytest.raises(ConfigError, match="full and ablated"):
        settings_for(TrainConfig(train=("x",), model="gns", invariant_features=True), 0.006)
    with pytest.raises(ConfigError, match="gravity"):
        settings_for(TrainConfig(train=("x",), gravity_given=True), 0.006, None)
    cfg = TrainConfig(train=("x",), invariant_features=True, latent=8, processor_steps=1)
    model = build_model("full", **model_args_for(cfg, settings_for(cfg, 0.006)))
    assert model.in_norm["liquid"].mean.shape[0] == 12 and model.in_norm["ll"].mean.shape[0] == 7


def test_huber_loss_equals_squared_error_for_small_residuals_and_grows_linearly(recipe_model, tiny_dataset):
    cfg, result = recipe_model
    episodes = EpisodeSet([str(tiny_dataset)])
    settings = settings_for(cfg, episodes.spacing, episodes.gravity_frame)
    win = [(0, 9, 0)]
    mse = batch_loss(result.model, episodes, settings, 0.0, win, torch.Generator(), "mse")
    near = batch_loss(result.model, episodes, settings, 0.0, win, torch.Generator(), "huber", huber_delta=1e6)
    torch.testing.assert_close(near, mse)
    far = batch_loss(result.model, episodes, settings, 0.0, win, torch.Generator(), "huber", huber_delta=1e-3)
    assert far < mse


@pytest.mark.parametrize("correction", [0.0, 0.5, 1.0])
def test_noise_correction_removes_that_share_of_the_position_noise(tiny_dataset, correction):
    """Integrating the target from the noisy inputs lands on the true next position plus (1 - c) times the
    last input position's noise."""
    episodes = EpisodeSet([str(tiny_dataset)])
    w = episodes.window(0, 7)
    x, a = noisy_inputs(w, 1e-3, torch.Generator().manual_seed(3), correction)
    noise = x[-1] - w.positions[-2]
    assert float(noise.abs().mean()) > 1e-4
    torch.testing.assert_close(next_position(x[-1], x[-2], a), w.positions[-1] + (1.0 - correction) * noise,
                               atol=1e-6, rtol=0)


def test_noise_correction_outside_zero_one_is_refused(tiny_dataset, tmp_path):
    with pytest.raises((ConfigError, ValueError), match="noise_correction"):  # refused by the config or by train
        train(small_config(tiny_dataset, tmp_path, noise_correction=1.5), progress=False)


def test_drift_adds_one_velocity_offset_that_the_target_removes(tiny_dataset):
    """Every input velocity of every particle moves by the same dv, the last input position stays, and the
    integrated target lands on the true next position."""
    episodes = EpisodeSet([str(tiny_dataset)])
    w = episodes.window(0, 7)
    x, a = noisy_inputs(w, 0.0, torch.Generator().manual_seed(4), 1.0, drift_std=2e-3)
    clean = w.positions[:-1]
    torch.testing.assert_close(x[-1], clean[-1])
    dv = (x[1:] - x[:-1]) - (clean[1:] - clean[:-1])  # [H, N, 3]
    assert float(dv[0, 0].norm()) > 1e-4
    torch.testing.assert_close(dv, dv[:1, :1].expand_as(dv), atol=1e-7, rtol=0)
    torch.testing.assert_close(next_position(x[-1], x[-2], a), w.positions[-1], atol=1e-7, rtol=0)


def test_acceleration_lags_size_the_network_and_are_checked():
    from fluidmanip.training.train_config import _MAX_LAGS, TrainConfig

    assert _MAX_LAGS == HISTORY - 1
    for lags, dim in ((0, 1), (2, 7), (None, 13)):  # 3 per lag, plus the density feature
        cfg = TrainConfig(train=("x",), invariant_features=True, density_feature=True, acceleration_lags=lags)
        settings = settings_for(cfg, 0.006)
        assert settings.acceleration_lags == lags and model_args_for(cfg, settings)["liquid_dim"] == dim
    for bad, match in (({"acceleration_lags": 5, "invariant_features": True}, "0 .. 4"),
                       ({"acceleration_lags": -1, "invariant_features": True}, "0 .. 4"),
                       ({"acceleration_lags": 2}, "invariant_features")):
        with pytest.raises(ValueError, match=match):
            TrainConfig(train=("x",), **bad)


def test_training_without_acceleration_lags_rolls_out(tiny_dataset, tmp_path):
    cfg = small_config(tiny_dataset, tmp_path / "lags", invariant_features=True, gravity_given=True, density_feature=True,
                       acceleration_lags=0, steps=2)
    ck = checkpoint.load(train(cfg, progress=False).checkpoint)
    assert ck["graph"]["acceleration_lags"] == 0 and ck["model_args"]["liquid_dim"] == 1
    sim, _ = checkpoint.simulator_from_checkpoint(tmp_path / "lags" / "checkpoint.pt")
    from fluidmanip.data.episodes import EpisodeFile

    with EpisodeFile(tiny_dataset) as ef:
        ep = ef.load(0)
    sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects], [o.plane for o in ep.objects])
    pred, _ = rollout(sim, ep.positions, ep.poses, 10)
    assert np.isfinite(pred).all()


def test_pairwise_trains_and_is_checked(tiny_dataset, tmp_path):
    from fluidmanip.training.train_config import TrainConfig

    for bad, match in (({"pairwise": True, "gravity_given": True}, "invariant_features"),
                       ({"pairwise": True, "invariant_features": True}, "gravity_given")):
        with pytest.raises(ValueError, match=match):
            TrainConfig(train=("x",), **bad)
    cfg = small_config(tiny_dataset, tmp_path / "pair", invariant_features=True, gravity_given=True, pairwise=True,
                       linear_skip=True, steps=2)
    result = train(cfg, progress=False)
    ck = checkpoint.load(result.checkpoint)
    assert ck["model_args"]["pairwise"] and ck["config"]["pairwise"]
    sim, _ = checkpoint.simulator_from_checkpoint(result.checkpoint)
    assert sim.model.pairwise and all(p.grad is None or torch.isfinite(p.grad).all() for p in sim.model.parameters())
    # The loss reaches both decoders (pairs and walls) of the trained network.
    episodes = EpisodeSet([tiny_dataset])
    gen = torch.Generator().manual_seed(0)
    loss = batch_loss(sim.model, episodes, sim.settings, 0.0, [(0, HISTORY + 2)], gen)
    loss.backward()
    for name in ("pair_decoder", "wall_decoder"):
        grads = [p.grad for p in getattr(sim.model, name).parameters()]
        assert all(g is not None for g in grads) and any(float(g.abs().max()) > 0 for g in grads), name


def test_support_memory_trains_rolls_out_and_is_checked(tiny_dataset, tmp_path):
    from fluidmanip.training.train_config import TrainConfig

    for bad, match in (({"support_memory": True, "gravity_given": True}, "support_memory splits"),
                       ({"support_memory": True, "invariant_features": True}, "support_memory splits"),
                       ({"support_memory": True, "invariant_features": True, "gravity_given": True,
                         "support_memory_clip": -1.0}, "support_memory_clip"),
                       ({"support_memory": True, "invariant_features": True, "gravity_given": True,
                         "support_memory_lags": 5}, "support_memory_lags must lie in 1 .. 4"),
                       ({"support_memory_smooth": True}, "support_memory_smooth weights")):
        with pytest.raises(ValueError, match=match):
            TrainConfig(train=("x",), **bad)
    cfg = small_config(tiny_dataset, tmp_path / "mem", invariant_features=True, gravity_given=True, pairwise=True,
                       acceleration_lags=0, support_memory=True, support_memory_init=0.8, support_memory_lags=3,
                       support_memory_smooth=True, steps=2)
    ck = checkpoint.load(train(cfg, progress=False).checkpoint)
    assert ck["graph"]["support_memory"] and ck["graph"]["memory_clip"] > 0 and ck["graph"]["memory_lags"] == 3
    assert ck["graph"]["memory_smooth"]
    assert ck["model_args"]["support_memory"] == 0 and ck["model_args"]["liquid_dim"] == 6
    sim, _ = checkpoint.simulator_from_checkpoint(tmp_path / "mem" / "checkpoint.pt")
    assert sim.model.memory is not None and abs(float(sim.model.memory.detach().mean()) - 0.8) < 0.05
    from fluidmanip.data.episodes import EpisodeFile

    with EpisodeFile(tiny_dataset) as ef:
        ep = ef.load(0)
    sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects], [o.plane for o in ep.objects])
    pred, _ = rollout(sim, ep.positions, ep.poses, 10)
    assert np.isfinite(pred).all()


def test_wall_intrusion_is_checked_and_trains_the_barrier_the_data_alone_never_reach(tiny_dataset, tmp_path):
    """The data never put a particle inside a wall, so the barrier's stiffness gets no gradient; windows whose
    liquid is shifted into the walls do."""
    from fluidmanip.training.train_config import TrainConfig

    with pytest.raises(ValueError, match="wall_intrusion must be a finite number >= 0 and <= 2"):
        TrainConfig(train=("x",), wall_intrusion=-0.5)
    start = float(np.log(np.expm1(1.0)))
    moved = {}
    for depth in (0.0, 1.5):
        cfg = small_config(tiny_dataset, tmp_path / f"in{depth}", invariant_features=True, gravity_given=True,
                           pairwise=True, signed_walls=True, wall_force="normal", wall_barrier=True,
                           wall_intrusion=depth, steps=4)
        ck = checkpoint.load(train(cfg, progress=False).checkpoint)
        assert ck["config"]["wall_intrusion"] == depth
        moved[depth] = abs(float(ck["model"]["barrier"]) - start)
    assert moved[0.0] < 1e-7 and moved[1.5] > 1e-5, moved  # start: float32 rounding of softplus^-1(1)


def test_restore_pole_is_checked_and_changes_what_the_intruded_windows_teach(tiny_dataset, tmp_path):
    """restore_pole needs the full noise correction; with it, a run trains end to end and its targets differ from
    the one-frame return's (same seed, same windows: different target statistics)."""
    from fluidmanip.training.train_config import TrainConfig

    with pytest.raises(ValueError, match="restore_pole sets how the noise is corrected"):
        TrainConfig(train=("x",), restore_pole=0.5, noise_correction=0.0)
    with pytest.raises(ValueError, match=r"restore_pole must lie in \[0, 1\)"):
        TrainConfig(train=("x",), restore_pole=1.0, noise_correction=1.0)
    spread = {}
    for pole in (None, 0.5):
        cfg = small_config(tiny_dataset, tmp_path / f"p{pole}", noise=0.05, noise_correction=1.0, restore_pole=pole,
                           wall_intrusion=1.0, steps=2)
        ck = checkpoint.load(train(cfg, progress=False).checkpoint)
        assert ck["config"]["restore_pole"] == pole
        spread[pole] = ck["model"]["target.std"]
    # The one-frame return answers the noise in full, so its targets spread wider than a decay at 0.5 per frame.
    assert bool((spread[None] > spread[0.5]).all()), spread


def test_intrusion_ramp_and_wall_entry_are_checked_and_reach_the_graphs(tiny_dataset, tmp_path):
    from fluidmanip.training.train_config import TrainConfig

    with pytest.raises(ValueError, match="intrusion_ramp builds up wall_intrusion"):
        TrainConfig(train=("x",), intrusion_ramp=2)
    with pytest.raises(ValueError, match="wall_entry moves the signed walls' points"):
        TrainConfig(train=("x",), wall_entry=True)
    cfg = small_config(tiny_dataset, tmp_path / "run", invariant_features=True, signed_walls=True, wall_entry=True,
                       wall_intrusion=1.0, intrusion_ramp=2, steps=2)
    ck = checkpoint.load(train(cfg, progress=False).checkpoint)
    assert ck["graph"]["wall_entry"] is True and ck["config"]["intrusion_ramp"] == 2
    sim, _ = checkpoint.simulator_from_checkpoint(tmp_path / "run" / "checkpoint.pt")
    assert sim.settings.wall_entry


def test_drift_walls_is_checked_and_reaches_the_targets(tiny_dataset, tmp_path):
    """drift_walls needs a drift and drift_correction a share; a run with it trains and keeps it in its checkpoint, and its targets differ from the
    plain drift's (the part along the walls and the bulk's offset stay)."""
    from fluidmanip.training.train_config import TrainConfig

    with pytest.raises(ValueError, match="drift_walls shapes the drift's target"):
        TrainConfig(train=("x",), drift_walls=True)
    with pytest.raises(ValueError, match="drift_correction must be a finite number >= 0 and <= 1"):
        TrainConfig(train=("x",), drift=0.1, drift_correction=1.5)
    spread = {}
    for walls in (False, True):
        cfg = small_config(tiny_dataset, tmp_path / f"w{walls}", drift=0.5, drift_walls=walls, steps=2)
        ck = checkpoint.load(train(cfg, progress=False).checkpoint)
        assert ck["config"]["drift_walls"] is walls
        spread[walls] = ck["model"]["target.std"]
    assert not torch.allclose(spread[False], spread[True]), spread
