"""The training loop's own decisions, each checked where it shows: the torchrun process group and device, window
sampling at the pushforward bounds, the inputs and loss of noisy, drifted and unrolled windows (also through a
wrapped network, as DistributedDataParallel hands it), and tiny runs watched step by step: the learning rate of
every step, which steps log and checkpoint, what reaches the loss and the normalizer fit, what a run writes (and
only into its out folder), mesh sharing, and resumes that are refused or continue.

Every test that trains calls ``train`` itself, with no run shared through a module fixture: mutmut picks the
tests of a mutant by the functions each test calls, so a check on a shared run would never see the mutant."""

import inspect
import os

import numpy as np
import pytest
import torch

from fluidmanip import checkpoint as checkpoints
from fluidmanip.errors import ConfigError
from fluidmanip.graph.build import HISTORY
from fluidmanip.integrator import next_position
from fluidmanip.models.mlp import Normalizer
from fluidmanip.training import train as T
from fluidmanip.training.train_config import TrainConfig
from learned_fixtures import EpisodeLengths, small_config, swap_two_moments

# A tiny model, one window per step, no validation unless a test asks for it.
TINY = dict(latent=8, processor_steps=1, batch_size=1, stats_samples=2, valid_every=0, checkpoint_every=2,
            log_every=2)


def cfg(**kw):
    return TrainConfig(train=("x.h5",), **kw)


# --- the schedule, the process group and the device ---

def test_a_one_step_schedule_ends_at_the_final_rate():
    c = cfg(lr_init=1e-3, lr_final=1e-5, steps=1)
    assert T.learning_rate(c, 0) == pytest.approx(1e-3, rel=1e-12)
    assert T.learning_rate(c, 1) == pytest.approx(1e-5, rel=1e-12)  # what the run logs after its one step


class _ProcessGroup:
    """Stands in for torch.distributed: records init_process_group and answers as a group of ``world``."""

    def __init__(self, monkeypatch, initialized=False, rank=1, world=2):
        self.inits, self.initialized = [], initialized
        monkeypatch.setattr(T.dist, "is_initialized", lambda: self.initialized)
        monkeypatch.setattr(T.dist, "init_process_group", self.init)
        monkeypatch.setattr(T.dist, "get_rank", lambda: rank)
        monkeypatch.setattr(T.dist, "get_world_size", lambda: world)

    def init(self, backend, *args, **kwargs):
        self.inits.append(backend)
        self.initialized = True


@pytest.mark.parametrize("cuda, override, backend", [(False, None, "gloo"), (True, None, "nccl"), (True, "gloo", "gloo"),
                                                     (False, "nccl", "gloo")])
def test_torchrun_starts_the_process_group_on_the_backend_the_machine_has(monkeypatch, cuda, override, backend):
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: cuda)
    if override is None:
        monkeypatch.delenv("FLUIDMANIP_BACKEND", raising=False)
    else:
        monkeypatch.setenv("FLUIDMANIP_BACKEND", override)
    group = _ProcessGroup(monkeypatch)
    assert T._distributed() == (1, 2)  # this process's rank and the world size, from the group
    assert group.inits == [backend]


def test_a_single_process_or_a_started_group_starts_no_process_group(monkeypatch):
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    group = _ProcessGroup(monkeypatch)
    assert T._distributed() == (0, 1) and group.inits == []
    monkeypatch.setenv("WORLD_SIZE", "1")
    assert T._distributed() == (0, 1) and group.inits == []
    monkeypatch.setenv("WORLD_SIZE", "2")
    group = _ProcessGroup(monkeypatch, initialized=True, rank=1, world=2)
    assert T._distributed() == (1, 2) and group.inits == []  # started already (e.g. by a caller): joined as it is


def test_each_torchrun_rank_takes_its_own_cuda_device_and_a_cpu_run_stays_on_the_cpu(monkeypatch):
    monkeypatch.delenv("LOCAL_RANK", raising=False)
    assert T._device(cfg(device="cuda")) == torch.device("cuda")
    assert T._device(cfg(device="cpu")) == torch.device("cpu")
    monkeypatch.setenv("LOCAL_RANK", "1")
    assert T._device(cfg(device="cuda")) == torch.device("cuda", 1)
    assert T._device(cfg(device="cuda:0")) == torch.device("cuda", 1)
    assert T._device(cfg(device="cpu")) == torch.device("cpu")


# --- window sampling at the pushforward bounds ---

def test_a_pushforward_of_one_step_unrolls_some_windows():
    rng = np.random.default_rng(1)
    unrolls = {T.sample_window(EpisodeLengths([40]), rng, 1)[2] for _ in range(200)}
    assert unrolls == {0, 1}


def test_an_episode_with_exactly_room_for_the_unroll_keeps_it():
    rng = np.random.default_rng(2)
    eps = EpisodeLengths([HISTORY + 3])  # frames t-H .. t, one unrolled step and its target: t = HISTORY is the only frame
    seen = {T.sample_window(eps, rng, 1) for _ in range(200)}
    assert seen == {(0, HISTORY, 1), (0, HISTORY, 0), (0, HISTORY + 1, 0)}


# --- inputs and loss of single windows ---

class _Constant(torch.nn.Module):
    """Predicts the acceleration ``acc`` (m / frame^2) everywhere, through its target normalizer."""

    def __init__(self, acc):
        super().__init__()
        self.target = Normalizer(3)
        self.target.set(torch.tensor([1e-4, -2e-4, 3e-4]), torch.tensor([2e-3, 3e-3, 4e-3]))
        self.acc = torch.tensor(acc)
        self.w = torch.nn.Parameter(torch.zeros(()))

    def forward(self, g):
        return self.target(self.acc.expand(g.num_liquid, 3)) + 0.0 * self.w


class _Wrapped(torch.nn.Module):
    """A network under ``.module``, as DistributedDataParallel holds it (the wrapper has no ``target``)."""

    def __init__(self, net):
        super().__init__()
        self.module = net

    def forward(self, g):
        return self.module(g)


@pytest.fixture(scope="module")
def episodes(tiny_dataset):
    from fluidmanip.data.windows import EpisodeSet

    return EpisodeSet([tiny_dataset])


def _gen(seed=7):
    return torch.Generator().manual_seed(seed)


def test_window_inputs_carry_the_noise_correction_and_drift_asked_for(episodes):
    from fluidmanip.data.windows import noisy_inputs

    settings = T.settings_for(cfg(), episodes.spacing)
    model = _Constant([0.0, 0.0, 0.0])
    w = episodes.window(0, 8)
    noise, drift = 0.5 * episodes.spacing, 0.25 * episodes.spacing
    x, poses, a = T.unrolled_inputs(model, episodes, settings, 0, 8, 0, noise, _gen(), 0.5, drift)
    x_want, a_want = noisy_inputs(w, noise, _gen(), 0.5, drift)
    torch.testing.assert_close(x, x_want, rtol=0, atol=0)
    torch.testing.assert_close(a, a_want, rtol=0, atol=0)
    torch.testing.assert_close(poses, w.poses, rtol=0, atol=0)
    # Without the options: velocity noise only (GNS), the target keeps the last position's noise.
    x, _, a = T.unrolled_inputs(model, episodes, settings, 0, 8, 0, noise, _gen())
    x_want, a_want = noisy_inputs(w, noise, _gen(), 0.0, 0.0)
    torch.testing.assert_close(x, x_want, rtol=0, atol=0)
    torch.testing.assert_close(a, a_want, rtol=0, atol=0)


def test_one_unrolled_step_ends_the_inputs_on_the_models_own_position(episodes):
    settings = T.settings_for(cfg(), episodes.spacing)
    acc = [0.0, 0.0, -1e-3]
    x, poses, a = T.unrolled_inputs(_Constant(acc), episodes, settings, 0, 8, 1, 0.0, _gen())
    truth = episodes.positions[0]
    torch.testing.assert_close(x[:-1], truth[8 - HISTORY + 1:9], rtol=0, atol=0)
    torch.testing.assert_close(x[-1], next_position(truth[8], truth[7], torch.tensor(acc)), atol=1e-6, rtol=0)
    torch.testing.assert_close(poses, episodes.poses[0][8 - HISTORY + 2:8 + 3], rtol=0, atol=0)
    torch.testing.assert_close(next_position(x[-1], x[-2], a), truth[10], atol=1e-6, rtol=0)


def test_each_unrolled_step_is_driven_by_the_poses_of_its_own_frame(episodes, monkeypatch):
    from fluidmanip import simulator

    settings = T.settings_for(cfg(), episodes.spacing)
    seen = []
    real = simulator.advance

    def advance(model, settings, meshes, history, pose_history, controls):
        seen.append((pose_history.clone(), controls.clone()))
        return real(model, settings, meshes, history, pose_history, controls)

    monkeypatch.setattr(simulator, "advance", advance)
    T.unrolled_inputs(_Constant([0.0, 0.0, -1e-3]), episodes, settings, 0, 8, 3, 0.0, _gen())
    poses = episodes.poses[0]
    assert len(seen) == 3
    for j, (history, controls) in enumerate(seen):
        torch.testing.assert_close(history, poses[8 - HISTORY + 1 + j:9 + j], rtol=0, atol=0)
        torch.testing.assert_close(controls, poses[9 + j], rtol=0, atol=0)
    assert not torch.equal(poses[9], poses[10])  # the container moves: a pose off by a frame would show


def _loss_by_hand(model, episodes, wins, noise, correction=0.0, drift=0.0, unroll=0):
    """The mean squared error of ``model`` on ``wins`` computed from the inputs directly."""
    from fluidmanip.data.windows import noisy_inputs

    errors = []
    gen = _gen()
    for i, t in wins:
        if unroll:
            _, _, a = T.unrolled_inputs(model, episodes, T.settings_for(cfg(), episodes.spacing), i, t, unroll, noise,
                                        gen, correction, drift)
        else:
            _, a = noisy_inputs(episodes.window(i, t), noise, gen, correction, drift)
        errors.append((model.target(model.acc.expand_as(a)) - model.target(a)) ** 2)
    return torch.cat(errors).mean()


def test_the_loss_sees_the_noise_correction_and_drift_of_its_windows(episodes):
    settings = T.settings_for(cfg(), episodes.spacing)
    model = _Constant([0.001, 0.0, -0.002])
    noise, drift = 0.5 * episodes.spacing, 0.25 * episodes.spacing
    wins = [(0, 8), (1, 12)]
    got = T.batch_loss(model, episodes, settings, noise, wins, _gen(), "mse", 1.0, 0.5, drift)
    torch.testing.assert_close(got, _loss_by_hand(model, episodes, wins, noise, 0.5, drift), rtol=1e-6, atol=0)
    got = T.batch_loss(model, episodes, settings, noise, wins, _gen())  # defaults: no correction, no drift
    torch.testing.assert_close(got, _loss_by_hand(model, episodes, wins, noise), rtol=1e-6, atol=0)
    assert not torch.allclose(got, _loss_by_hand(model, episodes, wins, noise, 1.0), rtol=1e-3)


def test_a_window_with_an_unroll_is_scored_after_the_unrolled_steps(episodes):
    settings = T.settings_for(cfg(), episodes.spacing)
    model = _Constant([0.001, 0.0, -0.002])
    got = T.batch_loss(model, episodes, settings, 0.0, [(0, 8, 2)], _gen())
    torch.testing.assert_close(got, _loss_by_hand(model, episodes, [(0, 8)], 0.0, unroll=2), rtol=1e-6, atol=0)
    assert not torch.allclose(got, T.batch_loss(model, episodes, settings, 0.0, [(0, 8, 0)], _gen()), rtol=1e-3)


def test_the_huber_loss_switches_at_one_standard_deviation_by_default(episodes):
    settings = T.settings_for(cfg(), episodes.spacing)
    model = _Constant([0.02, 0.0, -0.03])  # errors of several target standard deviations
    wins = [(0, 8), (1, 12)]
    loss = lambda **kw: T.batch_loss(model, episodes, settings, 0.0, wins, _gen(), loss="huber", **kw)  # noqa: E731
    torch.testing.assert_close(loss(), loss(huber_delta=1.0), rtol=0, atol=0)
    assert not torch.allclose(loss(huber_delta=1.0), loss(huber_delta=2.0), rtol=1e-3)


def test_a_wrapped_network_gives_the_loss_of_the_network_itself(episodes):
    settings = T.settings_for(cfg(), episodes.spacing)
    model = _Constant([0.001, 0.0, -0.002])
    wins = [(0, 8, 2), (1, 12, 0)]
    bare = T.batch_loss(model, episodes, settings, 0.0, wins, _gen())
    torch.testing.assert_close(T.batch_loss(_Wrapped(model), episodes, settings, 0.0, wins, _gen()), bare, rtol=0, atol=0)
    x, _, _ = T.unrolled_inputs(_Wrapped(model), episodes, settings, 0, 8, 2, 0.0, _gen())
    torch.testing.assert_close(x, T.unrolled_inputs(model, episodes, settings, 0, 8, 2, 0.0, _gen())[0], rtol=0, atol=0)


# --- tiny runs, watched ---

def _bound(fn, args, kwargs) -> dict:
    """``fn``'s arguments by name, defaults filled in."""
    b = inspect.signature(fn).bind(*args, **kwargs)
    b.apply_defaults()
    return dict(b.arguments)


def _watched(monkeypatch, tiny_dataset, out, **kw):
    """Train a tiny model with every step's learning rate, loss call, checkpoint, scalar and normalizer fit recorded."""
    from torch.utils.tensorboard import SummaryWriter

    calls = {"lr": [], "loss": [], "saved": [], "scalars": [], "fit": []}
    real_loss, real_fit, real_save = T.batch_loss, T.fit_normalizers, checkpoints.save
    real_step, real_scalar = torch.optim.Adam.step, SummaryWriter.add_scalar

    def loss(*args, **kwargs):
        value = real_loss(*args, **kwargs)
        calls["loss"].append((_bound(real_loss, args, kwargs), float(value.detach())))
        return value

    def fit(*args, **kwargs):
        calls["fit"].append(_bound(real_fit, args, kwargs))
        return real_fit(*args, **kwargs)

    def save(path, **content):
        calls["saved"].append(content["step"])
        return real_save(path, **content)

    def step(self, *args, **kwargs):
        calls["lr"].append([g["lr"] for g in self.param_groups])
        return real_step(self, *args, **kwargs)

    def scalar(self, tag, value, global_step=None, *args, **kwargs):
        calls["scalars"].append((tag, float(value), global_step))
        return real_scalar(self, tag, value, global_step, *args, **kwargs)

    monkeypatch.setattr(T, "batch_loss", loss)
    monkeypatch.setattr(T, "fit_normalizers", fit)
    monkeypatch.setattr(checkpoints, "save", save)
    monkeypatch.setattr(torch.optim.Adam, "step", step)
    monkeypatch.setattr(SummaryWriter, "add_scalar", scalar)
    c = small_config(tiny_dataset, out, **{**TINY, **kw})
    try:
        result = T.train(c, progress=False)
    finally:
        monkeypatch.undo()
    return c, result, calls


def test_every_step_runs_at_its_scheduled_learning_rate(tiny_dataset, tmp_path, monkeypatch):
    c, _, calls = _watched(monkeypatch, tiny_dataset, tmp_path / "run", steps=4, lr_init=1e-3, lr_final=1e-5)
    want = [T.learning_rate(c, s) for s in range(4)]
    assert [lrs[0] for lrs in calls["lr"]] == pytest.approx(want, rel=1e-12)
    assert want[0] != pytest.approx(want[-1])


def test_loss_and_learning_rate_are_logged_every_log_every_steps_and_at_the_end(tiny_dataset, tmp_path, monkeypatch):
    c, _, calls = _watched(monkeypatch, tiny_dataset, tmp_path / "run", steps=5, log_every=2, lr_init=1e-3,
                           lr_final=1e-5)
    losses = [value for _, value in calls["loss"]]
    want = []
    for s in (2, 4, 5):
        want += [("train/loss", pytest.approx(losses[s - 1], rel=1e-6), s),
                 ("train/lr", pytest.approx(T.learning_rate(c, s), rel=1e-6), s)]
    assert calls["scalars"] == want


@pytest.mark.parametrize("stop_after, saved", [(None, [2, 4, 5]), (3, [2, 3])])
def test_checkpoints_are_written_every_checkpoint_every_steps_and_where_the_run_ends(tiny_dataset, tmp_path, monkeypatch,
                                                                                      stop_after, saved):
    from torch.utils.tensorboard import SummaryWriter

    seen = []
    real = checkpoints.save
    monkeypatch.setattr(checkpoints, "save", lambda path, **content: (seen.append(content["step"]), real(path, **content))[1])
    monkeypatch.setattr(SummaryWriter, "add_scalar", lambda *a, **k: None)
    c = small_config(tiny_dataset, tmp_path / "run", **{**TINY, "steps": 5, "checkpoint_every": 2, "log_every": 5})
    assert T.train(c, progress=False, stop_after=stop_after).step == saved[-1]
    assert seen == saved


def test_the_loss_gets_the_configured_noise_drift_and_loss_options_in_metres(tiny_dataset, tmp_path, monkeypatch):
    from fluidmanip.data.windows import EpisodeSet

    spacing = EpisodeSet([tiny_dataset]).spacing
    _, _, calls = _watched(monkeypatch, tiny_dataset, tmp_path / "run", steps=2, noise=0.5, drift=0.25,
                           noise_correction=0.75, loss="huber", huber_delta=0.7)
    assert len(calls["loss"]) == 2
    for args, _ in calls["loss"]:
        assert args["noise_std"] == pytest.approx(0.5 * spacing, rel=1e-12)
        assert args["drift_std"] == pytest.approx(0.25 * spacing, rel=1e-12)
        assert (args["loss"], args["huber_delta"], args["noise_correction"]) == ("huber", 0.7, 0.75)


def test_a_new_run_fits_its_normalizers_on_noisy_windows_without_the_given_gravity(tiny_dataset, tmp_path, monkeypatch):
    from fluidmanip.data.windows import EpisodeSet

    data = EpisodeSet([tiny_dataset])
    _, result, calls = _watched(monkeypatch, tiny_dataset, tmp_path / "run", steps=1, gravity_given=True, noise=0.5,
                                drift=0.25, noise_correction=0.75, stats_samples=3, seed=5)
    (fit,) = calls["fit"]
    assert fit["noise_std"] == pytest.approx(0.5 * data.spacing, rel=1e-12)
    assert fit["drift_std"] == pytest.approx(0.25 * data.spacing, rel=1e-12)
    assert (fit["samples"], fit["seed"], fit["noise_correction"]) == (3, 5, 0.75)
    assert fit["target_shift"] == pytest.approx(data.gravity_frame, rel=1e-12)  # the network predicts a - g
    ck = checkpoints.load(result.checkpoint)
    assert ck["graph"]["gravity"] == pytest.approx(data.gravity_frame, rel=1e-12)


def test_a_run_writes_its_config_logs_and_a_complete_checkpoint_into_out_only(tiny_dataset, tmp_path, monkeypatch):
    from fluidmanip.data.windows import EpisodeSet
    from fluidmanip.typed_config import load_yaml, to_dict

    monkeypatch.chdir(tmp_path)
    out = tmp_path / "run"
    c = small_config(tiny_dataset, out, **{**TINY, "steps": 1, "seed": 2})
    result = T.train(c, progress=False)
    assert sorted(os.listdir(tmp_path)) == ["run"]  # nothing beside out (TensorBoard's default is ./runs)
    assert load_yaml(TrainConfig, out / "config.yaml") == c
    assert [p.name.startswith("events.out.tfevents") for p in (out / "tensorboard").iterdir()] == [True]
    ck = checkpoints.load(out / "checkpoint.pt")
    assert ck["config"] == to_dict(c) and ck["spacing"] == EpisodeSet([tiny_dataset]).spacing
    net = checkpoints.model_from_checkpoint(ck)  # the saved sizes rebuild the saved weights
    assert sum(p.numel() for p in net.parameters()) == sum(p.numel() for p in result.model.parameters())
    assert ck["model_args"]["latent"] == 8 and result.model.state_dict().keys() == net.state_dict().keys()


def test_a_baselines_oversampled_meshes_are_made_once_per_scene_layout(tiny_dataset, tmp_path, monkeypatch):
    made, seen = [], []
    real_prepare, real_loss = T.prepare_meshes, T.batch_loss

    def prepare(settings, meshes):
        made.append(meshes)
        return real_prepare(settings, meshes)

    def loss(model, episodes, *args, **kwargs):
        seen.append(list(episodes.meshes))
        return real_loss(model, episodes, *args, **kwargs)

    monkeypatch.setattr(T, "prepare_meshes", prepare)
    monkeypatch.setattr(T, "batch_loss", loss)
    T.train(small_config(tiny_dataset, tmp_path / "run", **{**TINY, "model": "gns", "steps": 1}), progress=False)
    (meshes,) = seen
    assert len(meshes) == 2 and meshes[0] is meshes[1]  # the tiny file's two episodes share one layout
    assert len(made) == 2  # once for the training episodes, once for the validation file


def _stopped_run(tiny_dataset, out, **kw):
    c = small_config(tiny_dataset, out, **{**TINY, "steps": 3, "checkpoint_every": 1, "log_every": 1, **kw})
    T.train(c, progress=False, stop_after=1)
    return c


def test_refused_resumes_name_the_checkpoint_and_leave_the_run_as_it_was(tiny_dataset, tmp_path):
    out = tmp_path / "run"
    c = _stopped_run(tiny_dataset, out)
    path = out / "checkpoint.pt"
    before = {p.name: p.read_bytes() for p in (path, out / "config.yaml")}
    with pytest.raises(ConfigError, match=r"latent 8 \(now 16\)") as err:
        T.train(small_config(tiny_dataset, out, **{**TINY, "steps": 3, "latent": 16}), resume=True, progress=False)
    assert str(path) in str(err.value) and str(out / "config.yaml") in str(err.value)
    assert {p.name: p.read_bytes() for p in (path, out / "config.yaml")} == before
    swap_two_moments(path)
    with pytest.raises(ConfigError, match="optimizer moments of shape") as err:
        T.train(c, resume=True, progress=False)
    assert f"--resume: {path} holds" in str(err.value)


def test_a_resumed_runs_progress_bar_counts_on_from_the_checkpoints_step(tiny_dataset, tmp_path, capsys):
    c = _stopped_run(tiny_dataset, tmp_path / "run")
    capsys.readouterr()
    assert T.train(c, resume=True).step == 3
    err = capsys.readouterr().err
    assert "1/3" in err and "3/3" in err and "0/3" not in err
