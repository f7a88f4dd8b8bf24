"""``rollout --project-crossings / --no-project-crossings`` and ``--floor-catch / --no-floor-catch``: the
checkpoint's setting unless told otherwise."""

import pytest
import torch


@pytest.fixture
def projecting_checkpoint(work):
    """The tiny checkpoint with the crossing projection baked into its graph settings, as the demo model has it."""
    ckpt = torch.load(work / "run/checkpoint.pt", weights_only=True)
    ckpt["graph"]["crossing_offset"] = 0.002  # not the half spacing --project-crossings gives a checkpoint without it
    path = work / "projecting.pt"
    torch.save(ckpt, path)
    return path


def _record_offset(monkeypatch) -> dict:
    """Record the crossing offset of the simulator the command builds (``seen["offset"]``)."""
    from fluidmanip import checkpoint as checkpoints

    seen = {}
    real = checkpoints.simulator_from_checkpoint

    def spy(*a, **k):
        sim, ckpt = real(*a, **k)
        seen["offset"] = sim.settings.crossing_offset
        seen["floor_catch"] = sim.settings.floor_catch
        return sim, ckpt

    monkeypatch.setattr(checkpoints, "simulator_from_checkpoint", spy)
    return seen


@pytest.mark.parametrize("flag, offset", [(None, 0.002), ("--project-crossings", 0.002), ("--no-project-crossings", 0.0)])
def test_projection_flag(work, cli, monkeypatch, projecting_checkpoint, flag, offset):
    seen = _record_offset(monkeypatch)
    args = ["rollout", "--checkpoint", projecting_checkpoint, "--data", work / "tiny.h5", "--out", work / "roll.h5", "--quiet"]
    code, _, err = cli(*args, *([flag] if flag else []))
    assert code == 0, err
    assert seen["offset"] == pytest.approx(offset)


def test_projection_can_be_turned_on_for_a_checkpoint_without_it(work, cli, monkeypatch):
    seen = _record_offset(monkeypatch)
    code, _, err = cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out",
                       work / "roll.h5", "--quiet", "--project-crossings")
    assert code == 0, err
    assert seen["offset"] == pytest.approx(0.5 * 0.006)


@pytest.mark.parametrize("flag, caught", [(None, True), ("--floor-catch", True), ("--no-floor-catch", False)])
def test_floor_catch_flag(work, cli, monkeypatch, flag, caught):
    ckpt = torch.load(work / "run/checkpoint.pt", weights_only=True)
    ckpt["graph"]["floor_catch"] = True
    torch.save(ckpt, work / "catching.pt")
    seen = _record_offset(monkeypatch)
    args = ["rollout", "--checkpoint", work / "catching.pt", "--data", work / "tiny.h5", "--out", work / "roll.h5", "--quiet"]
    code, _, err = cli(*args, *([flag] if flag else []))
    assert code == 0, err
    assert seen["floor_catch"] is caught and seen["offset"] == 0.0


def test_floor_catch_can_be_turned_on_for_a_checkpoint_without_it(work, cli, monkeypatch):
    seen = _record_offset(monkeypatch)
    code, _, err = cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out",
                       work / "roll.h5", "--quiet", "--floor-catch")
    assert code == 0, err
    assert seen["floor_catch"] is True
