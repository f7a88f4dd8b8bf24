"""Inputs that used to give a result of NaN, misaligned data or a quietly changed request now fail."""

import os
import socket
import subprocess
import sys

import h5py
import numpy as np
import pytest
import torch
import yaml

from conftest import assert_refused, fingerprint


def edit(path, fn):
    with h5py.File(path, "r+") as f:
        fn(f)
    return path


def nan_positions(f):
    ds = f["episodes/00001/positions"]
    x = ds[()]
    x[7, 3] = np.nan
    ds[...] = x


def nan_poses(f):
    ds = f["episodes/00000/poses"]
    x = ds[()]
    x[4, 1, 0] = np.inf
    ds[...] = x


def short_poses(f):
    g = f["episodes/00000"]
    poses = g["poses"][()]
    del g["poses"]
    g.create_dataset("poses", data=poses[:-3])


def wrong_particle_attr(f):
    f["episodes/00000"].attrs["particles"] = 61


@pytest.mark.parametrize("breaker, problem", [
    (nan_positions, "episode 00001: non-finite positions (first at frame 7)"),
    (nan_poses, "episode 00000: non-finite poses (first at frame 4)"),
    (short_poses, "episode 00000: poses have shape (9, 2, 7), expected (12, 2, 7)"),
    (wrong_particle_attr, "episode 00000: attribute particles = 61 but positions hold 60"),
])
def test_inspect_names_the_problem(work, cli, breaker, problem):
    edit(work / "tiny.h5", breaker)
    before = fingerprint(work)
    code, _, err = cli("inspect", work / "tiny.h5")
    assert code == 1 and f"problem: {problem}" in err and "Traceback" not in err, err
    assert fingerprint(work) == before


@pytest.mark.parametrize("breaker, message", [
    (nan_positions, "non-finite positions"), (nan_poses, "non-finite poses"), (short_poses, "poses have shape"),
    (wrong_particle_attr, "attribute particles = 61"),
])
@pytest.mark.parametrize("command", ["rollout", "render", "train"])
def test_commands_refuse_broken_episodes(work, cli, breaker, message, command):
    edit(work / "tiny.h5", breaker)
    (work / "t.yaml").write_text(f"train: [{work / 'tiny.h5'}]\nout: {work / 'new'}\nsteps: 2\nvalid_every: 0\n")
    before = fingerprint(work)
    if command == "rollout":
        r = cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out",
                work / "roll.h5", "--quiet")
    elif command == "render":
        ep = "1" if breaker is nan_positions else "0"
        r = cli("render", work / "tiny.h5", "--episode", ep, "--out", work / "render")
    else:
        r = cli("train", "--config", work / "t.yaml", "--quiet")
    assert_refused(r, 2, message)
    assert fingerprint(work) == before
    assert not (work / "roll.h5").exists() and not (work / "new").exists() and not (work / "render").exists()


def _checkpoint_with(work, change):
    path = work / "run" / "checkpoint.pt"
    ckpt = torch.load(path, weights_only=True)
    change(ckpt)
    bad = work / "bad.pt"
    torch.save(ckpt, bad)
    return bad


def test_rollout_refuses_nan_weights(work, cli):
    def poison(ckpt):
        k = next(k for k, v in ckpt["model"].items() if v.is_floating_point() and v.numel() > 1)
        ckpt["model"][k][0] = float("nan")

    bad = _checkpoint_with(work, poison)
    before = fingerprint(work)
    r = cli("rollout", "--checkpoint", bad, "--data", work / "tiny.h5", "--out", work / "roll.h5", "--quiet")
    assert_refused(r, 2, "non-finite weights")
    assert fingerprint(work) == before and not (work / "roll.h5").exists()


def test_rollout_that_diverges_stops_with_the_frame(work, cli):
    def blow_up(ckpt):  # finite weights whose activations overflow float32
        for k, v in ckpt["model"].items():
            if v.is_floating_point() and "weight" in k:
                ckpt["model"][k] = v * 1e30

    bad = _checkpoint_with(work, blow_up)
    r = cli("rollout", "--checkpoint", bad, "--data", work / "tiny.h5", "--out", work / "roll.h5", "--quiet")
    assert_refused(r, 2, "non-finite at frame 6", "of 60 particles")
    assert not (work / "roll.h5").exists() and not list(work.glob(".roll.h5.*"))


def _scene(work, change):
    cfg = yaml.safe_load((work / "tiny.yaml").read_text())
    change(cfg)
    path = work / "changed.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def _set_motion_nan(cfg):
    cfg["objects"][1]["motion"]["linear"][0][1][0] = float("nan")


def _negative_particles(cfg):
    cfg["liquid"][0]["particles"] = -5


def _zero_dt(cfg):
    cfg["dt"] = 0


def _millimetres(cfg):
    cfg["objects"][1]["scale"] = 1000.0


def _list_for_mapping(cfg):
    cfg["objects"][1]["motion"] = [1, 2]


@pytest.mark.parametrize("change, message", [
    (_set_motion_nan, "non-finite pose"), (_negative_particles, "asks for -5 particles"),
    (_zero_dt, "dt must be a positive number"), (_millimetres, "millimetres"),
    (_list_for_mapping, "expected a mapping"),
])
def test_generate_refuses_a_bad_scene_before_simulating(work, cli, change, message):
    scene = _scene(work, change)
    before = fingerprint(work)
    r = cli("generate", "--scene", scene, "--out", work / "new.h5", "--quiet")
    assert_refused(r, 2, message)
    assert fingerprint(work) == before
    assert not (work / "new.h5").exists() and not (work / "new.h5.parts").exists()


@pytest.mark.parametrize("args, message", [
    (["--frames", "0"], "--frames: must be at least 1"), (["--workers", "0"], "--workers: must be at least 1"),
    (["--episodes", "0"], "--episodes: must be at least 1"), (["--spacing", "-0.002"], "--spacing"),
    (["--spacing", "nan"], "--spacing"),
])
def test_generate_refuses_requests_it_cannot_honour(work, cli, args, message):
    r = cli("generate", "--scene", work / "tiny.yaml", "--out", work / "new.h5", "--quiet", *args)
    assert_refused(r, 2, message)
    assert not (work / "new.h5").exists()


@pytest.mark.parametrize("args, message", [
    (["--frames", "0"], "at least 7"), (["--frames", "6"], "at least 7"),
    (["--episodes", "99"], "episode position(s) 99 are out of range"),
    (["--episodes", "-1"], "episode position(s) -1 are out of range"),
])
def test_rollout_refuses_requests_it_cannot_honour(work, cli, args, message):
    before = fingerprint(work)
    r = cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "roll.h5",
            "--quiet", *args)
    assert_refused(r, 2, message)
    assert fingerprint(work) == before and not (work / "roll.h5").exists()


def test_rollout_of_a_file_without_complete_episodes(work, cli):
    edit(work / "tiny.h5", lambda f: [g.attrs.__setitem__("complete", False) for g in f["episodes"].values()])
    r = cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "roll.h5", "--quiet")
    assert_refused(r, 2, "holds no complete episode")
    assert not (work / "roll.h5").exists()


def test_rollout_on_data_of_another_spacing(work, cli):
    edit(work / "tiny.h5", lambda f: f.attrs.__setitem__("spacing", 0.004))
    before = fingerprint(work)
    r = cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "roll.h5", "--quiet")
    assert_refused(r, 2, "trained on particles 6 mm apart", "has 4 mm")
    assert fingerprint(work) == before


@pytest.mark.parametrize("entry, message", [
    ("steps: -5", "steps must be at least 1, got -5"), ("latent: 0", "latent must be at least 1"),
    ("lr_final: 0", "lr_final must be a finite number > 0"), ("batch_size: 0", "batch_size must be at least 1"),
    ("checkpoint_every: 0", "checkpoint_every must be at least 1"), ("r_liquid: -1.8", "r_liquid must be"),
    ("lr_init: -1e-4", "lr_init must be"), ("lr_init: .nan", "lr_init must be a finite number"),
    ("valid_rollout_frames: 3", "valid_rollout_frames must be at least 7"),
])
def test_train_config_out_of_range(work, cli, entry, message):
    (work / "t.yaml").write_text(f"train: [{work / 'tiny.h5'}]\nout: {work / 'new'}\n{entry}\n")
    r = cli("train", "--config", work / "t.yaml", "--quiet")
    assert_refused(r, 2, "t.yaml", message)
    assert not (work / "new").exists()


def test_train_resume_with_nothing_to_resume(work, cli):
    (work / "t.yaml").write_text(f"train: [{work / 'tiny.h5'}]\nout: {work / 'new'}\nsteps: 2\nvalid_every: 0\n")
    r = cli("train", "--config", work / "t.yaml", "--resume", "--quiet")
    assert_refused(r, 2, "--resume", "there is no")
    assert not (work / "new").exists()


def test_yaml_exponent_without_a_dot_is_a_number(work):
    from fluidmanip.typed_config import load_yaml
    from fluidmanip.training.train_config import TrainConfig

    (work / "t.yaml").write_text("train: [a.h5]\nlr_init: 5e-4\nlr_final: 1E-6\n")
    cfg = load_yaml(TrainConfig, work / "t.yaml")
    assert cfg.lr_init == 5e-4 and cfg.lr_final == 1e-6


def _parts_left_by_a_killed_merge(work):
    """Generate into OUT, then put OUT's episodes back as parts with a merge lock of a dead process: what a
    generate killed (or out of disk) in its final merge leaves behind."""
    from fluidmanip.data import generate as generation

    out = work / "gen.h5"
    parts = work / "gen.h5.parts"
    real = generation.merge
    generation.merge = lambda *a, **k: "test"  # stop before merging: the parts stay
    try:
        generation.generate(str(work / "tiny.yaml"), 2, 0, out, progress=False)
    finally:
        generation.merge = real
    assert not out.exists() and len(list(parts.glob("episode_*.h5"))) == 2
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (parts / ".merge-lock").write_text(f"{socket.gethostname()} {dead.pid}\n")
    return out, parts


def test_a_stale_merge_lock_is_taken_over(work, cli):
    out, parts = _parts_left_by_a_killed_merge(work)
    code, stdout, err = cli("generate", "--scene", work / "tiny.yaml", "--episodes", "2", "--out", out, "--quiet")
    assert code == 0, err
    assert '"complete": true' in stdout and out.is_file() and not parts.exists()


def test_a_live_merge_lock_is_not_reported_complete(work, cli):
    out, parts = _parts_left_by_a_killed_merge(work)
    (parts / ".merge-lock").write_text(f"{socket.gethostname()} {os.getpid()}\n")  # this process: alive
    code, stdout, err = cli("generate", "--scene", work / "tiny.yaml", "--episodes", "2", "--out", out, "--quiet")
    assert code == 0 and '"complete": false' in stdout and "holds the merge lock" in err
    assert not out.exists()


def test_a_merge_that_runs_out_of_disk_releases_its_lock(work, cli, monkeypatch):
    from fluidmanip.data import generate as generation
    from fluidmanip.errors import NoSpaceError

    out, parts = _parts_left_by_a_killed_merge(work)
    (parts / ".merge-lock").unlink()

    def full(path, nbytes, what):
        raise NoSpaceError(f"{what} {path} needs up to 1 MB, but only 0.0 MB can be written")

    monkeypatch.setattr(generation, "require_space", full)
    r = cli("generate", "--scene", work / "tiny.yaml", "--episodes", "2", "--out", out, "--quiet")
    assert_refused(r, 1, "merged file", "needs up to")
    assert not out.exists() and len(list(parts.glob("episode_*.h5"))) == 2 and not (parts / ".merge-lock").exists()
    monkeypatch.undo()
    code, stdout, err = cli("generate", "--scene", work / "tiny.yaml", "--episodes", "2", "--out", out, "--quiet")
    assert code == 0 and '"complete": true' in stdout and '"simulated": 0' in stdout, err


def test_a_diverged_training_keeps_its_last_checkpoint(work):
    from fluidmanip import checkpoint as checkpoints
    from fluidmanip.errors import NonFiniteError

    path = work / "run" / "checkpoint.pt"
    before = fingerprint(work / "run")
    with pytest.raises(NonFiniteError, match="training diverged at step 7"):
        checkpoints.save(path, model={"w": torch.tensor([1.0, float("nan")])}, step=7)
    assert fingerprint(work / "run") == before


class _Payload:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_a_pickle_payload_in_a_checkpoint_never_runs(work, cli):
    marker = work / "ran"
    torch.save({"model": {}, "variant": "full", "model_args": {}, "graph": {}, "x": _Payload(str(marker))}, work / "evil.pt")
    r = cli("rollout", "--checkpoint", work / "evil.pt", "--data", work / "tiny.h5", "--out", work / "o.h5", "--quiet")
    assert_refused(r, 2, "evil.pt", "not a readable fluidmanip checkpoint")
    assert not marker.exists()


def test_import_onto_an_existing_file(work, cli):
    before = fingerprint(work)
    r = cli("import", work, "--scene", work / "tiny.yaml", "--out", work / "tiny.h5")
    assert_refused(r, 2, "exists")
    assert fingerprint(work) == before


def test_a_solver_config_with_nan(work, cli):
    (work / "solver.yaml").write_text("relaxation: .nan\n")
    r = cli("generate", "--scene", work / "tiny.yaml", "--solver-config", work / "solver.yaml", "--out", work / "o.h5", "--quiet")
    assert_refused(r, 2, "relaxation is NaN")
    assert not (work / "o.h5").exists()
