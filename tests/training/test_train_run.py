"""One training run of a tiny model, watched from inside: what ``train`` hands each step (windows, unrolls, noise,
learning rate, loss options), when it logs and checkpoints, what a checkpoint holds, and the out-folder checks
that refuse a run before anything is written."""

from pathlib import Path

import pytest
import torch

from fluidmanip import checkpoint as checkpoints
from fluidmanip.errors import ConfigError
from fluidmanip.training import train as T
from learned_fixtures import small_config

KW = dict(latent=8, processor_steps=1, batch_size=3, stats_samples=2, steps=5, checkpoint_every=2, valid_every=0,
          log_every=2, noise=0.5, drift=0.25, noise_correction=0.5, loss="huber", huber_delta=0.7, pushforward=2,
          pushforward_after=3, seed=3, lr_init=1e-3, lr_final=1e-4)


@pytest.fixture(scope="module")
def watched(tiny_dataset, tmp_path_factory):
    """A 5-step run with every per-step call recorded."""
    mp = pytest.MonkeyPatch()
    calls = {"unroll": [], "loss": [], "lr": [], "saved": [], "scalars": []}
    real_sample, real_loss, real_save = T.sample_window, T.batch_loss, checkpoints.save

    def sample(episodes, rng, max_unroll):
        calls["unroll"].append(max_unroll)
        return real_sample(episodes, rng, max_unroll)

    def loss(model, episodes, settings, noise_std, windows, gen, *args):
        calls["loss"].append((noise_std, len(windows), args))
        return real_loss(model, episodes, settings, noise_std, windows, gen, *args)

    def save(path, **kw):
        calls["saved"].append(kw["step"])
        return real_save(path, **kw)

    real_step = torch.optim.Adam.step

    def adam_step(self, *a, **k):
        calls["lr"].append(self.param_groups[0]["lr"])
        return real_step(self, *a, **k)

    from torch.utils.tensorboard import SummaryWriter

    real_scalar = SummaryWriter.add_scalar

    def scalar(self, tag, value, step=None, *a, **k):
        calls["scalars"].append((tag, step))
        return real_scalar(self, tag, value, step, *a, **k)

    mp.setattr(T, "sample_window", sample)
    mp.setattr(T, "batch_loss", loss)
    mp.setattr(checkpoints, "save", save)
    mp.setattr(torch.optim.Adam, "step", adam_step)
    mp.setattr(SummaryWriter, "add_scalar", scalar)
    out = tmp_path_factory.mktemp("watched") / "nested" / "run"  # parents are made
    try:
        result = T.train(small_config(tiny_dataset, out, **KW), progress=False)
    finally:
        mp.undo()
    return result, calls, out


def test_each_step_gets_a_batch_of_windows_with_the_unroll_from_its_start_step(watched):
    _, calls, _ = watched
    assert calls["unroll"] == [0] * 9 + [2] * 6  # batch 3; pushforward 2 from step 3 (the fourth) on
    assert len(calls["loss"]) == 5 and all(n == 3 for _, n, _ in calls["loss"])


def test_noise_drift_and_loss_options_reach_the_loss_in_metres(watched, tiny_dataset):
    from fluidmanip.data.windows import EpisodeSet

    spacing = EpisodeSet([tiny_dataset]).spacing
    _, calls, _ = watched
    for noise_std, _, args in calls["loss"]:
        assert noise_std == pytest.approx(0.5 * spacing)
        assert args[0] == "huber" and args[1] == 0.7 and args[2] == 0.5 and args[3] == pytest.approx(0.25 * spacing)


def test_every_step_runs_at_the_scheduled_learning_rate(watched):
    _, calls, _ = watched
    cfg = small_config(Path("x.h5"), "o", **KW)
    assert calls["lr"] == pytest.approx([T.learning_rate(cfg, s) for s in range(5)], rel=1e-12)


def test_logs_and_checkpoints_on_their_steps_and_at_the_end(watched):
    result, calls, out = watched
    assert calls["saved"] == [2, 4, 5]  # every 2 steps, and the last
    assert calls["scalars"] == [("train/loss", 2), ("train/lr", 2), ("train/loss", 4), ("train/lr", 4),
                                ("train/loss", 5), ("train/lr", 5)]
    assert result.step == 5 and result.checkpoint == out / "checkpoint.pt"
    assert (out / "config.yaml").is_file() and any((out / "tensorboard").iterdir())


def test_the_checkpoint_holds_what_resume_and_the_simulator_need(watched, tiny_dataset):
    from fluidmanip.data.windows import EpisodeSet

    result, _, out = watched
    ck = checkpoints.load(out / "checkpoint.pt")
    assert ck["step"] == 5 and ck["variant"] == "full" and len(ck["rng"]) == 1
    assert ck["config"]["noise"] == 0.5 and ck["config"]["seed"] == 3
    assert ck["model_args"] == {"latent": 8, "steps": 1, "layers": 2, "ol_dim": 8}
    assert ck["graph"]["r_liquid"] == pytest.approx(1.8 * EpisodeSet([tiny_dataset]).spacing)
    assert ck["spacing"] == EpisodeSet([tiny_dataset]).spacing
    for k, v in result.model.state_dict().items():
        assert torch.equal(ck["model"][k], v), k
    assert ck["optimizer"]["state"][0]["step"] == 5


def test_the_seed_sets_the_weights(tiny_dataset, tmp_path):
    kw = dict(KW, steps=1, pushforward=0)
    a = T.train(small_config(tiny_dataset, tmp_path / "a", **kw), progress=False).model.state_dict()
    b = T.train(small_config(tiny_dataset, tmp_path / "b", **kw), progress=False).model.state_dict()
    c = T.train(small_config(tiny_dataset, tmp_path / "c", **dict(kw, seed=4)), progress=False).model.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_max_episodes_limits_the_training_data(tiny_dataset, tmp_path, monkeypatch):
    seen = []
    real = T.sample_window

    def sample(episodes, rng, max_unroll):
        seen.append(len(episodes))
        return real(episodes, rng, max_unroll)

    monkeypatch.setattr(T, "sample_window", sample)
    T.train(small_config(tiny_dataset, tmp_path / "one", **dict(KW, steps=1, max_episodes=1)), progress=False)
    T.train(small_config(tiny_dataset, tmp_path / "all", **dict(KW, steps=1)), progress=False)
    assert seen == [1] * 3 + [2] * 3


def test_a_progress_bar_counts_the_steps_by_default(tiny_dataset, tmp_path, capsys):
    T.train(small_config(tiny_dataset, tmp_path / "bar", **dict(KW, steps=2)))
    err = capsys.readouterr().err
    assert "train full" in err and "2/2" in err
    T.train(small_config(tiny_dataset, tmp_path / "quiet", **dict(KW, steps=2)), progress=False)
    assert "train full" not in capsys.readouterr().err


def test_validation_uses_the_first_episode_of_its_file_and_is_optional(tiny_dataset, tmp_path, monkeypatch):
    seen = []
    real = T.validate
    monkeypatch.setattr(T, "validate", lambda model, valid, *a: (seen.append(len(valid)), real(model, valid, *a))[1])
    T.train(small_config(tiny_dataset, tmp_path / "v1", **dict(KW, steps=1, valid_every=1, valid_windows=1)), progress=False)
    assert seen == [1]  # the tiny file holds 2 episodes
    r = T.train(small_config(tiny_dataset, tmp_path / "none", **dict(KW, steps=1, valid=None, valid_every=1)), progress=False)
    assert r.step == 1 and seen == [1]


def test_validation_data_of_another_spacing_is_refused(tiny_dataset, tmp_path, monkeypatch):
    from fluidmanip.data import windows

    real = windows.EpisodeSet

    class Coarser(real):
        def __init__(self, paths, device="cpu", max_episodes=None):
            super().__init__(paths, device, max_episodes)
            if max_episodes == 1:  # the validation set
                self.spacing = self.spacing * (1 + 1e-9)

    monkeypatch.setattr(T, "EpisodeSet", Coarser)
    with pytest.raises(ConfigError, match=r"has particle spacing .* the training data .*; validate on data of the training spacing"):
        T.train(small_config(tiny_dataset, tmp_path / "sp", **dict(KW, steps=1)), progress=False)
    assert not (tmp_path / "sp").exists()


def test_validation_scores_are_logged_on_their_steps(tiny_dataset, tmp_path, monkeypatch):
    from torch.utils.tensorboard import SummaryWriter

    tags = []
    real = SummaryWriter.add_scalar
    monkeypatch.setattr(SummaryWriter, "add_scalar", lambda self, tag, v, step=None, *a, **k: (tags.append((tag, step)), real(self, tag, v, step, *a, **k)))
    T.train(small_config(tiny_dataset, tmp_path / "v", **dict(KW, steps=2, valid_every=2, valid_windows=1)), progress=False)
    assert ("valid/one_step_mse", 2) in tags and ("valid/rollout_chamfer_m", 2) in tags
    assert not any(t.startswith("valid/") and s != 2 for t, s in tags)


def test_out_checks_refuse_the_run_before_writing(tiny_dataset, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ConfigError, match=f"out {f} is a file, not a folder"):
        T.train(small_config(tiny_dataset, f, **KW), progress=False)
    with pytest.raises(ConfigError, match=r"--resume: there is no .*checkpoint.pt to continue"):
        T.train(small_config(tiny_dataset, tmp_path / "none", **KW), resume=True, progress=False)
    assert not (tmp_path / "none").exists()
    run = tmp_path / "run"
    T.train(small_config(tiny_dataset, run, **dict(KW, steps=1)), progress=False)
    before = (run / "checkpoint.pt").read_bytes()
    with pytest.raises(ConfigError, match=r"already holds a run .*add --resume to continue it, or choose another out \(--set out=...\)"):
        T.train(small_config(tiny_dataset, run, **dict(KW, steps=1)), progress=False)
    assert (run / "checkpoint.pt").read_bytes() == before
