"""Tiny inputs for the reliability suite, built once per session, and the helpers every case uses.

Each case copies what it needs into its own temporary folder, breaks it, runs the command line
in this process (``main(argv)``, a few through a real subprocess) and checks three things: the exit
status, one ``error: ...`` line on stderr without a traceback, and that every input file is
byte-identical afterwards.
"""

import hashlib
import os
import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # learned_fixtures

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    """A folder with a 2-episode, 12-frame, 60-particle episode file (``tiny.h5``), its scene (``tiny.yaml``
    with ``box.stl`` and ``slab.obj``) and a 2-step checkpoint trained on it (``run/checkpoint.pt``)."""
    from fluidmanip.data.generate import generate
    from fluidmanip.training.train_config import TrainConfig
    from fluidmanip.training.train import train
    from learned_fixtures import write_tiny_scene

    d = tmp_path_factory.mktemp("reliability")
    scene = write_tiny_scene(d, frames=12, particles=60)
    generate(str(scene), 2, 0, d / "tiny.h5", progress=False)
    cfg = TrainConfig(train=(str(d / "tiny.h5"),), out=str(d / "run"), latent=8, processor_steps=1, steps=2,
                      batch_size=1, stats_samples=4, checkpoint_every=1, valid_every=0, log_every=1)
    train(cfg, progress=False)
    return d


@pytest.fixture
def work(tiny, tmp_path):
    """A fresh copy of the tiny inputs in this test's temporary folder (the session's stay untouched)."""
    for p in tiny.iterdir():
        if p.is_dir():
            shutil.copytree(p, tmp_path / p.name)
        else:
            shutil.copy2(p, tmp_path / p.name)
    return tmp_path


def fingerprint(*roots: Path) -> dict:
    """Path -> SHA-256 of every file under ``roots`` (files or folders), to compare before and after."""
    out = {}
    for root in roots:
        root = Path(root)
        files = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
        for p in files:
            out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@pytest.fixture
def cli(capsys, monkeypatch):
    """Run ``fluidmanip ARGS`` in this process; returns ``(exit status, stdout, stderr)``."""
    from fluidmanip.cli import main

    monkeypatch.delenv("FLUIDMANIP_DEBUG", raising=False)

    def run(*args, cwd=None):
        if cwd is not None:
            monkeypatch.chdir(cwd)
        capsys.readouterr()
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:  # argparse
            code = exc.code
        captured = capsys.readouterr()
        return code, captured.out, captured.err

    return run


def assert_refused(result, code: int, *fragments: str) -> str:
    """``result`` from :func:`cli` ended with exit status ``code`` and one ``error:`` line holding ``fragments``."""
    status, _, err = result
    lines = [line for line in err.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("error: ")]
    assert status == code, err
    assert "Traceback" not in err, err
    assert len(errors) == 1, err
    for f in fragments:
        assert f in errors[0], errors[0]
    return errors[0]
