"""Checkpoint selection (`select_every`): the trainer screens the raw network on held-out pours and keeps the best
weights as OUT/best.pt; a worse later screen never replaces them, and a stopped run resumes its screens."""

import json
import math

import pytest
import torch

from fluidmanip import checkpoint as checkpoints
from fluidmanip.errors import ConfigError
from fluidmanip.simulator import GraphSettings
from fluidmanip.training import selection, train as train_module
from fluidmanip.training.selection import best_of, load_screen, screen
from fluidmanip.training.train import train
from fluidmanip.training.train_config import TrainConfig
from learned_fixtures import small_config

KW = dict(latent=8, processor_steps=1, steps=4, batch_size=1, stats_samples=2, checkpoint_every=100, valid_every=0,
          log_every=1, select_every=2, select_episodes=1, select_frames=10)


def test_selection_options_are_checked():
    with pytest.raises(ValueError, match="select_every screens the episodes of select_data"):
        TrainConfig(train=("x",), select_every=100)
    with pytest.raises(ValueError, match="select_frames must be at least 7"):
        TrainConfig(train=("x",), select_data=("v.h5",), select_every=100, select_frames=6)
    with pytest.raises(ValueError, match="select_episodes must be at least 1"):
        TrainConfig(train=("x",), select_data=("v.h5",), select_every=100, select_episodes=0)


def test_load_screen_names_what_the_file_lacks(tiny_dataset, tmp_path):
    eps = load_screen([str(tiny_dataset)], 2, 10)
    assert [e.positions.shape[0] for e in eps] == [10, 10] and eps[0].container is None  # the tiny box is no jug
    with pytest.raises(ConfigError, match="fewer than select_episodes = 3"):
        load_screen([str(tiny_dataset)], 3, 10)
    with pytest.raises(ConfigError, match="fewer than select_frames = 500"):
        load_screen([str(tiny_dataset)], 1, 500)
    with pytest.raises(ConfigError, match="does not exist"):
        load_screen([str(tmp_path / "missing.h5")], 1, 10)


def test_best_of_takes_the_lowest_finite_screen():
    hist = [{"step": 2, "chamfer_mm": math.nan}, {"step": 4, "chamfer_mm": 7.0}, {"step": 6, "chamfer_mm": 5.0},
            {"step": 8, "chamfer_mm": 5.0}]
    assert best_of(hist)["step"] == 6
    assert best_of([{"step": 2, "chamfer_mm": math.nan}])["step"] == 2
    assert best_of([]) is None


def test_a_worse_later_screen_keeps_the_best_weights(tiny_dataset, tmp_path, monkeypatch):
    scores = iter([9.0, 4.0, 6.0])
    monkeypatch.setattr(train_module, "screen", lambda *a: {"chamfer_mm": next(scores), "episodes": {}})
    cfg = small_config(tiny_dataset, tmp_path / "run", select_data=(str(tiny_dataset),), **{**KW, "steps": 6})
    result = train(cfg, progress=False)
    best = checkpoints.load(tmp_path / "run" / "best.pt")
    last = checkpoints.load(result.checkpoint)
    assert best["step"] == 4 and last["step"] == 6 and result.best["step"] == 4
    assert any(not torch.equal(best["model"][k], last["model"][k]) for k in best["model"])
    record = json.loads((tmp_path / "run" / "selection.json").read_text())
    assert [s["step"] for s in record["screens"]] == [2, 4, 6] and record["best"]["step"] == 4
    assert [s["chamfer_mm"] for s in last["selection"]] == [9.0, 4.0, 6.0]


def test_best_pt_holds_the_weights_its_screen_measured(tiny_dataset, tmp_path, one_thread):
    cfg = small_config(tiny_dataset, tmp_path / "run", select_data=(str(tiny_dataset),), **KW)
    result = train(cfg, progress=False)
    record = json.loads((tmp_path / "run" / "selection.json").read_text())
    assert [s["step"] for s in record["screens"]] == [2, 4]
    best = checkpoints.load(tmp_path / "run" / "best.pt")
    assert best["step"] == record["best"]["step"] == result.best["step"]
    model = checkpoints.model_from_checkpoint(best)
    again = screen(model, GraphSettings(**best["graph"]), "cpu", load_screen([str(tiny_dataset)], 1, 10))
    assert again["chamfer_mm"] == pytest.approx(record["best"]["chamfer_mm"], rel=1e-6)
    assert math.isfinite(again["chamfer_mm"]) and again["chamfer_mm"] > 0


def test_a_stopped_run_resumes_its_screens(tiny_dataset, tmp_path, one_thread):
    kw = dict(select_data=(str(tiny_dataset),), **KW)
    whole = train(small_config(tiny_dataset, tmp_path / "a", **kw), progress=False)
    cfg = small_config(tiny_dataset, tmp_path / "b", **kw)
    train(cfg, progress=False, stop_after=2)
    part = train(cfg, resume=True, progress=False)
    a = json.loads((tmp_path / "a" / "selection.json").read_text())["screens"]
    b = json.loads((tmp_path / "b" / "selection.json").read_text())["screens"]
    assert [s["step"] for s in b] == [2, 4]
    assert [s["chamfer_mm"] for s in a] == [s["chamfer_mm"] for s in b]
    assert whole.best["step"] == part.best["step"]


def test_the_screen_leaves_the_model_in_training_mode(tiny_dataset):
    from fluidmanip.models.registry import build_model

    ep = load_screen([str(tiny_dataset)], 1, 8)
    settings = GraphSettings(r_liquid=0.01, r_object=0.015)
    model = build_model("full", latent=8, steps=1, layers=1, ol_dim=8)
    model.train()
    assert selection.screen(model, settings, "cpu", ep)["episodes"]
    assert model.training


def test_a_warm_start_screens_its_own_weights_first(tiny_dataset, tmp_path, monkeypatch):
    base = train(small_config(tiny_dataset, tmp_path / "base", **{**KW, "select_every": 0}), progress=False).checkpoint
    scores = iter([3.0, 4.0, 5.0])
    monkeypatch.setattr(train_module, "screen", lambda *a: {"chamfer_mm": next(scores), "episodes": {}})
    cfg = small_config(tiny_dataset, tmp_path / "warm", select_data=(str(tiny_dataset),), init_from=str(base), **KW)
    result = train(cfg, progress=False)
    assert result.best["step"] == 0
    best, start = checkpoints.load(tmp_path / "warm" / "best.pt"), checkpoints.load(base)
    assert best["step"] == 0
    for k in start["model"]:
        assert torch.equal(best["model"][k], start["model"][k]), k
