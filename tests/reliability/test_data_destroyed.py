"""Commands whose output would replace one of their inputs, or a run, refuse before writing anything."""

import os
import shutil

from conftest import assert_refused, fingerprint


def test_rollout_onto_its_data_file(work, cli):
    before = fingerprint(work)
    r = cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "tiny.h5", "--quiet")
    assert_refused(r, 2, "is the --data file")
    assert fingerprint(work) == before


def test_rollout_onto_its_checkpoint(work, cli):
    before = fingerprint(work)
    r = cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out",
            work / "run/checkpoint.pt", "--quiet")
    assert_refused(r, 2, "is the --checkpoint file")
    assert fingerprint(work) == before


def test_rollout_through_a_link_to_its_data(work, cli):
    os.symlink(work / "tiny.h5", work / "link.h5")
    before = fingerprint(work / "tiny.h5")
    r = cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "link.h5", "--quiet")
    assert_refused(r, 2, "is the --data file")
    assert fingerprint(work / "tiny.h5") == before


def test_rollout_onto_another_episode_file(work, cli):
    shutil.copy(work / "tiny.h5", work / "other.h5")
    before = fingerprint(work)
    r = cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "other.h5", "--quiet")
    assert_refused(r, 2, "is not a rollout file")
    assert fingerprint(work) == before


def test_rollout_replaces_its_own_earlier_output(work, cli):
    args = ("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "roll.h5", "--quiet")
    assert cli(*args)[0] == 0
    assert cli(*args)[0] == 0


def _train_config(work, **extra):
    text = f"train: [{work / 'tiny.h5'}]\nout: {work / 'run'}\nlatent: 8\nprocessor_steps: 1\nsteps: 4\nbatch_size: 1\n" \
           "stats_samples: 4\ncheckpoint_every: 1\nvalid_every: 0\nlog_every: 1\n"
    text += "".join(f"{k}: {v}\n" for k, v in extra.items())
    path = work / "train.yaml"
    path.write_text(text)
    return path


def test_train_into_a_folder_that_holds_a_run(work, cli):
    cfg = _train_config(work)
    before = fingerprint(work)
    r = cli("train", "--config", cfg, "--quiet")
    assert_refused(r, 2, "already holds a run", "--resume")
    assert fingerprint(work) == before


def test_resume_with_a_conflicting_setting_rewrites_nothing(work, cli):
    cfg = _train_config(work)
    before = fingerprint(work)
    r = cli("train", "--config", cfg, "--resume", "--set", "latent=16", "--quiet")
    assert_refused(r, 2, "--resume", "latent 8 (now 16)")
    assert fingerprint(work) == before  # config.yaml included


def test_generate_onto_a_checkpoint(work, cli):
    before = fingerprint(work)
    r = cli("generate", "--scene", work / "tiny.yaml", "--out", work / "run/checkpoint.pt", "--quiet")
    assert_refused(r, 2, "not a readable HDF5 file")
    assert fingerprint(work) == before


def test_generate_onto_a_file_of_other_settings(work, cli):
    before = fingerprint(work)
    r = cli("generate", "--scene", work / "tiny.yaml", "--episodes", "2", "--seed", "5", "--out", work / "tiny.h5", "--quiet")
    assert_refused(r, 2, "other settings")
    assert fingerprint(work) == before


def test_export_into_a_folder_of_files(work, cli):
    (work / "mine").mkdir()
    (work / "mine" / "notes.txt").write_text("keep me")
    before = fingerprint(work)
    r = cli("export", work / "tiny.h5", "--format", "vtk", "--out", work / "mine")
    assert_refused(r, 2, "not empty")
    assert fingerprint(work) == before
