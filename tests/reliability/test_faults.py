"""Faults of the machine: a full disk, a killed process, stale temporaries, a request too large for it."""

import os
import resource
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from conftest import assert_refused, fingerprint

ENV = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")


def _file_size_limit(nbytes):
    """A child whose files cannot grow past ``nbytes``: writes fail with EFBIG, as on a full disk."""
    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))

    return apply


def _run_limited(args, nbytes, cwd, prelude=""):
    code = prelude + "import sys\nfrom fluidmanip.cli import main\nsys.argv = ['fluidmanip'] + sys.argv[1:]\nsys.exit(main())\n"
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, env=ENV, cwd=cwd,
                          preexec_fn=_file_size_limit(nbytes), timeout=300)


def _one_error_line(r, code):
    assert r.returncode == code, (r.returncode, r.stderr[-2000:])
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in r.stderr, r.stderr[-2000:]
    return lines[0]


def _no_temporaries(folder):
    return [p.name for p in folder.rglob("*") if ".tmp" in p.name]


@pytest.mark.slow
def test_rollout_on_a_full_disk_keeps_the_last_output(work, cli):
    args = ("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "roll.h5", "--quiet")
    assert cli(*args)[0] == 0
    before = fingerprint(work)
    line = _one_error_line(_run_limited(args, 20_000, work), 1)
    assert "roll.h5" in line and "MB" in line
    assert fingerprint(work) == before and not _no_temporaries(work)


@pytest.mark.slow
def test_a_write_that_meets_a_full_disk_midway_is_removed(work, cli):
    # Without the size check up front, HDF5 itself meets the limit in the middle of the file.
    args = ("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "roll.h5", "--quiet")
    assert cli(*args)[0] == 0
    before = fingerprint(work)
    prelude = "import fluidmanip.rollout\nfluidmanip.rollout.require_space = lambda *a, **k: None\n"
    line = _one_error_line(_run_limited(args, 20_000, work, prelude), 1)
    assert "no space left" in line
    assert fingerprint(work) == before and not _no_temporaries(work)


@pytest.mark.slow
def test_generate_on_a_full_disk(work):
    line = _one_error_line(_run_limited(("generate", "--scene", work / "tiny.yaml", "--out", work / "new.h5", "--quiet"),
                                        20_000, work), 1)
    assert "needs up to" in line
    assert not (work / "new.h5").exists() and not _no_temporaries(work)


@pytest.mark.slow
@pytest.mark.parametrize("checked", [True, False], ids=["checked-before", "met-midway"])
def test_train_on_a_full_disk_keeps_the_last_checkpoint(work, checked):
    (work / "t.yaml").write_text(f"train: [{work / 'tiny.h5'}]\nout: {work / 'run'}\nlatent: 8\nprocessor_steps: 1\n"
                                 "steps: 4\nbatch_size: 1\nstats_samples: 4\ncheckpoint_every: 1\nvalid_every: 0\n")
    before = fingerprint(work / "run" / "checkpoint.pt")
    prelude = "" if checked else "import fluidmanip.checkpoint\nfluidmanip.checkpoint.require_space = lambda *a, **k: None\n"
    line = _one_error_line(_run_limited(("train", "--config", work / "t.yaml", "--resume", "--quiet"), 20_000, work,
                                        prelude), 1)
    assert "checkpoint" in line and ("needs up to" if checked else "no space left") in line
    assert fingerprint(work / "run" / "checkpoint.pt") == before and not _no_temporaries(work / "run")


def _children(pid):
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(entry))
    return out


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_killing_generate_kills_its_workers_and_the_rerun_completes(work):
    cfg = yaml.safe_load((work / "tiny.yaml").read_text())
    cfg["frames"] = 200  # long enough to be killed in the middle
    (work / "long.yaml").write_text(yaml.safe_dump(cfg))
    args = [sys.executable, "-m", "fluidmanip.cli", "generate", "--scene", str(work / "long.yaml"), "--episodes", "3",
            "--workers", "2", "--out", str(work / "long.h5"), "--quiet"]
    parent = subprocess.Popen(args, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    workers = []
    while time.time() < deadline and len(workers) < 2:
        time.sleep(0.5)
        # The pool's workers (not the resource tracker): processes running spawn_main with a pipe handle.
        workers = [c for c in _children(parent.pid) if b"spawn_main" in open(f"/proc/{c}/cmdline", "rb").read()]
    assert len(workers) == 2, "the workers did not start"
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.time() + 15
    while time.time() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.2)
    assert not any(_alive(w) for w in workers), "workers outlived their killed parent"
    r = subprocess.run(args, capture_output=True, text=True, env=ENV, timeout=600)
    assert r.returncode == 0 and '"complete": true' in r.stdout, r.stderr[-2000:]
    assert not _no_temporaries(work)
    # The resumed file holds what an uninterrupted run writes, bit for bit.
    from fluidmanip.data.episodes import EpisodeFile
    from fluidmanip.data.generate import generate

    generate(str(work / "long.yaml"), 3, 0, work / "reference.h5", progress=False)
    with EpisodeFile(work / "long.h5") as a, EpisodeFile(work / "reference.h5") as b:
        assert a.names == b.names == ["00000", "00001", "00002"]
        for name in a.names:
            assert np.array_equal(a.load(name).positions, b.load(name).positions), name


@pytest.mark.slow
def test_train_killed_resumes_from_its_last_checkpoint(work):
    import torch

    run = work / "new"
    (work / "t.yaml").write_text(f"train: [{work / 'tiny.h5'}]\nout: {run}\nlatent: 8\nprocessor_steps: 1\nsteps: 5000\n"
                                 "batch_size: 1\nstats_samples: 4\ncheckpoint_every: 5\nvalid_every: 0\nlog_every: 50\n")
    args = [sys.executable, "-m", "fluidmanip.cli", "train", "--config", str(work / "t.yaml"), "--quiet"]
    proc = subprocess.Popen(args, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 180
    while time.time() < deadline and not (run / "checkpoint.pt").exists():
        time.sleep(0.2)
    time.sleep(1.0)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (run / "checkpoint.pt").exists(), "no checkpoint was written before the kill"
    step = torch.load(run / "checkpoint.pt", weights_only=True)["step"]
    assert 0 < step < 5000
    r = subprocess.run(args + ["--resume", "--stop-after", str(step + 10)], capture_output=True, text=True, env=ENV, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert torch.load(run / "checkpoint.pt", weights_only=True)["step"] == step + 10
    assert not _no_temporaries(run)


def _dead_pid():
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_stale_temporaries_are_removed_on_the_next_start(work, cli):
    import socket

    run = work / "run"
    dead = _dead_pid()
    stale = [run / f".checkpoint.pt.{socket.gethostname()}~{dead}.abc123.tmp", run / f"checkpoint.pt.{dead}.tmp"]
    live = run / f".checkpoint.pt.{socket.gethostname()}~{os.getpid()}.def456.tmp"  # a writer still running
    other_host = run / f".checkpoint.pt.elsewhere~{dead}.ghi789.tmp"  # cannot be checked from here
    for p in stale + [live, other_host]:
        p.write_bytes(b"")
    (work / "t.yaml").write_text(f"train: [{work / 'tiny.h5'}]\nout: {run}\nlatent: 8\nprocessor_steps: 1\nsteps: 3\n"
                                 "batch_size: 1\nstats_samples: 4\ncheckpoint_every: 1\nvalid_every: 0\n")
    code, _, err = cli("train", "--config", work / "t.yaml", "--resume", "--quiet")
    assert code == 0, err
    assert not any(p.exists() for p in stale) and live.exists() and other_host.exists()


def test_stale_rollout_and_generate_temporaries_are_removed(work, cli):
    import socket

    dead = _dead_pid()
    roll_tmp = work / f".roll.h5.{socket.gethostname()}~{dead}.abc123.tmp"
    roll_tmp.write_bytes(b"")
    assert cli("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", work / "roll.h5",
               "--quiet")[0] == 0
    assert not roll_tmp.exists()
    parts = work / "gen.h5.parts"
    parts.mkdir()
    part_tmp = parts / f".episode_00000.h5.{socket.gethostname()}~{dead}.abc123.tmp"
    merge_tmp = work / f"gen.h5.{dead}.tmp"  # the name a merge used before
    part_tmp.write_bytes(b"")
    merge_tmp.write_bytes(b"")
    code, _, err = cli("generate", "--scene", work / "tiny.yaml", "--out", work / "gen.h5", "--quiet")
    assert code == 0, err
    assert not part_tmp.exists() and not merge_tmp.exists() and not parts.exists()


def test_a_particle_count_beyond_the_limit_is_refused_before_allocating(work, cli):
    r = cli("generate", "--scene", "rotation", "--spacing", "0.0005", "--out", work / "huge.h5", "--quiet")
    assert_refused(r, 2, "1728000 particles", "--max-particles")
    r = cli("generate", "--scene", "rotation", "--spacing", "0.0005", "--max-particles", "2000000", "--out", work / "huge.h5",
            "--quiet")
    assert_refused(r, 2, "hours", "--force")
    assert not (work / "huge.h5").exists() and not (work / "huge.h5.parts").exists()


def test_a_request_beyond_the_memory_is_refused(work, cli, monkeypatch):
    from fluidmanip.data import generate as generation

    monkeypatch.setattr(generation, "available_memory", lambda: 300 * 2**20)
    r = cli("generate", "--scene", work / "tiny.yaml", "--out", work / "new.h5", "--quiet")
    assert_refused(r, 2, "GiB", "are available", "--force")
    assert not (work / "new.h5").exists()


@pytest.fixture
def small_disk(tmp_path):
    """A 40 KiB file system (tmpfs), where this process may mount one (root on Linux); skipped elsewhere."""
    mount = tmp_path / "small"
    mount.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=40k", "tmpfs", str(mount)],
                                           capture_output=True).returncode != 0:
        pytest.skip("cannot mount a small file system here")
    yield mount
    subprocess.run(["umount", str(mount)], capture_output=True)


@pytest.mark.slow
def test_a_really_full_disk_midway(work, small_disk):
    args = ("rollout", "--checkpoint", work / "run/checkpoint.pt", "--data", work / "tiny.h5", "--out", small_disk / "r.h5",
            "--quiet")
    prelude = "import fluidmanip.rollout\nfluidmanip.rollout.require_space = lambda *a, **k: None\n"
    before = fingerprint(work)
    line = _one_error_line(_run_limited(args, resource.RLIM_INFINITY, work, prelude), 1)
    assert "No space left on device" in line
    assert not any(small_disk.iterdir()) and fingerprint(work) == before
