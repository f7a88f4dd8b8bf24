"""Inputs that used to end in a traceback end in one line naming the input and what is wrong."""

import os
import subprocess
import sys
import tempfile

import h5py
import numpy as np
import pytest
import torch

from conftest import assert_refused, fingerprint

ENV = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")


def foreign(path):
    with h5py.File(path, "w") as f:
        f.create_dataset("x", data=np.zeros(3))


def no_root_attrs(path):
    with h5py.File(path, "r+") as f:
        del f.attrs["spacing"]
        del f.attrs["solver"]


def no_meshes(path):
    with h5py.File(path, "r+") as f:
        del f["meshes"]


def no_episodes(path):
    with h5py.File(path, "r+") as f:
        del f["episodes"]


def no_object_attrs(path):
    with h5py.File(path, "r+") as f:
        del f["episodes/00000"].attrs["object_meshes"]


def no_positions(path):
    with h5py.File(path, "r+") as f:
        del f["episodes/00000/positions"]


BROKEN = [(foreign, "not a fluidmanip episode file"), (no_root_attrs, "lacks spacing, solver"),
          (no_meshes, "lacks /meshes"), (no_episodes, "lacks /episodes"),
          (no_object_attrs, "missing object_meshes"), (no_positions, "missing positions")]


@pytest.mark.parametrize("breaker, message", BROKEN)
@pytest.mark.parametrize("command", ["rollout", "render", "train", "export"])
def test_foreign_or_partial_files(work, cli, breaker, message, command):
    breaker(work / "tiny.h5")
    (work / "t.yaml").write_text(f"train: [{work / 'tiny.h5'}]\nout: {work / 'o'}\nsteps: 2\nvalid_every: 0\n")
    before = fingerprint(work)
    if command == "rollout":
        r = cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "o.h5", "--quiet")
    elif command == "render":
        r = cli("render", work / "tiny.h5", "--out", work / "o")
    elif command == "export":
        r = cli("export", work / "tiny.h5", "--format", "npz", "--out", work / "o")
    else:
        r = cli("train", "--config", work / "t.yaml", "--quiet")
    assert_refused(r, 2, message)
    assert fingerprint(work) == before and not (work / "o.h5").exists()
    assert not (work / "o").exists() or not any((work / "o").iterdir())  # export may leave its empty --out folder


@pytest.mark.parametrize("breaker, problem", BROKEN[1:])
def test_inspect_lists_what_a_partial_file_lacks(work, cli, breaker, problem):
    breaker(work / "tiny.h5")
    code, _, err = cli("inspect", work / "tiny.h5")
    assert code == 1 and "Traceback" not in err and err.strip().splitlines()[-1].startswith("error: "), err
    assert any(word in err for word in ("missing", "incomplete")), err


@pytest.mark.parametrize("args, message", [
    (["--episode", "5"], "episode position 5 is out of range"), (["--episode", "-1"], "out of range"),
    (["--frames", "0", "40"], "--frames 40"), (["--stride", "0"], "--stride: must be at least 1"),
])
def test_render_out_of_range(work, cli, args, message):
    r = cli("render", work / "tiny.h5", "--out", work / "o", *args)
    assert_refused(r, 2, message)
    assert not (work / "o").exists()


def test_evaluate_an_empty_rollout(work, cli):
    assert cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "roll.h5",
               "--quiet")[0] == 0
    with h5py.File(work / "roll.h5", "r+") as f:
        for g in f["episodes"].values():
            g.attrs["complete"] = False
    r = cli("evaluate", work / "roll.h5", "--out", work / "report", "--no-leaks")
    assert_refused(r, 2, "holds no complete episode")


def test_evaluate_a_non_finite_rollout(work, cli):
    assert cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "roll.h5",
               "--quiet")[0] == 0
    with h5py.File(work / "roll.h5", "r+") as f:
        ds = f["episodes/00000/predicted"]
        x = ds[()]
        x[9] = np.nan
        ds[...] = x
    r = cli("evaluate", work / "roll.h5", "--out", work / "report", "--no-leaks")
    assert_refused(r, 2, "non-finite predicted (first at frame 9)")
    assert not (work / "report").exists()


def test_evaluate_an_episode_file(work, cli):
    r = cli("evaluate", work / "tiny.h5", "--out", work / "report")
    assert_refused(r, 2, "not a fluidmanip rollout file")


def test_train_config_that_is_a_list(work, cli):
    (work / "t.yaml").write_text("- train\n- steps\n")
    assert_refused(cli("train", "--config", work / "t.yaml"), 2, "t.yaml", "expected a mapping")


def test_scene_file_that_is_a_list(work, cli):
    (work / "s.yaml").write_text("- objects\n")
    assert_refused(cli("generate", "--scene", work / "s.yaml", "--out", work / "o.h5"), 2, "expected a mapping")


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_cuda(work, cli):
    r = cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "o.h5",
            "--device", "cuda", "--quiet")
    assert_refused(r, 2, "no CUDA GPU", "--device cpu")
    r = cli("generate", "--scene", work / "tiny.yaml", "--out", work / "o.h5", "--device", "cuda", "--quiet")
    assert_refused(r, 2, "no CUDA GPU", "--device cpu")
    (work / "t.yaml").write_text(f"train: [{work / 'tiny.h5'}]\nout: {work / 'o'}\ndevice: cuda\n")
    assert_refused(cli("train", "--config", work / "t.yaml"), 2, "no CUDA GPU", "cpu")
    assert not (work / "o.h5").exists() and not (work / "o").exists()


def _bad_checkpoint(work, change):
    ckpt = torch.load(work / "run/checkpoint.pt", weights_only=True)
    change(ckpt)
    torch.save(ckpt, work / "bad.pt")
    return work / "bad.pt"


@pytest.mark.parametrize("change, message", [
    (lambda c: c.__setitem__("variant", "nonsense"), "unknown model 'nonsense'"),
    (lambda c: c["model_args"].__setitem__("latent", 32), "the weights do not fit"),
    (lambda c: c["model_args"].__setitem__("colour", 3), "do not fit variant"),
    (lambda c: c["graph"].__setitem__("colour", 3), "graph settings do not fit"),
    (lambda c: c.pop("graph"), "no 'graph' entry"),
])
def test_mismatched_checkpoints(work, cli, change, message):
    bad = _bad_checkpoint(work, change)
    r = cli("rollout", "--checkpoint", bad, "--data", work / "tiny.h5", "--out", work / "o.h5", "--quiet")
    assert_refused(r, 2, "bad.pt", message)


def test_an_output_folder_that_cannot_be_written(work, cli, monkeypatch):
    # Tests may run as root, for whom no folder is read-only: the refusal is what the file system would say.
    def refuse(*a, dir=None, **k):
        raise PermissionError(13, "Permission denied", dir)

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    before = fingerprint(work)
    r = cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "ro" / "o.h5",
            "--quiet")
    assert_refused(r, 1, "Permission denied", str(work / "ro"))
    assert fingerprint(work) == before


def test_an_unexpected_failure_is_one_line_and_debug_shows_it(work, cli, monkeypatch):
    from fluidmanip import rollout as rollouts

    def broken(*a, **k):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(rollouts, "rollout_file", broken)
    r = cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "o.h5", "--quiet")
    assert_refused(r, 1, "unexpected ZeroDivisionError", "--debug")
    with pytest.raises(ZeroDivisionError):
        cli("--debug", "rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "o.h5")


def test_argument_errors_are_one_line(cli):
    assert_refused(cli("generate", "--episodes", "many", "--scene", "x", "--out", "y"), 2, "--episodes", "--help")
    assert_refused(cli("nonsense"), 2, "invalid choice")


@pytest.mark.slow
def test_a_real_process_prints_one_line_and_the_environment_variable_shows_the_traceback(work):
    args = [sys.executable, "-m", "fluidmanip.cli", "render", str(work / "tiny.h5"), "--episode", "9", "--out", str(work / "o")]
    r = subprocess.run(args, capture_output=True, text=True, env=ENV)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and r.stderr.startswith("error: "), r.stderr
    r = subprocess.run(args, capture_output=True, text=True, env=dict(ENV, FLUIDMANIP_DEBUG="1"))
    assert r.returncode != 0 and "Traceback" in r.stderr and "DataError" in r.stderr


def test_a_file_with_a_zero_time_step(work, cli):
    with h5py.File(work / "tiny.h5", "r+") as f:
        f.attrs["dt"] = 0.0
    code, _, err = cli("inspect", work / "tiny.h5")
    assert code == 1 and "problem: root attribute dt = 0.0 is not a positive number" in err, err
    r = cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "o.h5", "--quiet")
    assert_refused(r, 2, "root attribute dt = 0.0 is not a positive number")
