"""`fluidmanip view`, `export` and `import` as a user runs them: outputs, and one clear line on bad input."""

import json
import os
import subprocess
import sys

import pytest
import yaml

from exchange_fixtures import write_episodes
from fluidmanip.cli import main

ENV = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "fluidmanip.cli", *map(str, args)], capture_output=True, text=True,
                          env=ENV, cwd=cwd)


@pytest.mark.slow
def test_export_then_import_round_trip(tmp_path):
    src = write_episodes(tmp_path / "e.h5", episodes=1, frames=6, side=3)
    r = cli("export", src, "--format", "ply", "--out", tmp_path / "ply")
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [str(tmp_path / "ply" / "00000")]
    scene = tmp_path / "scene.yaml"
    scene.write_text(yaml.safe_dump({"name": "back", "objects": [{"name": "floor", "mesh": "floor", "plane": True}],
                                     "liquid": []}))
    r = cli("import", tmp_path / "ply" / "00000", "--scene", scene, "--out", tmp_path / "back.h5",
            "--pattern", "particles_*.ply", "--dt", 1 / 60)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["episodes"][0]["frames"] == 6
    assert "valid            yes" in cli("inspect", tmp_path / "back.h5").stdout


@pytest.fixture(scope="module")
def episodes(tmp_path_factory):
    return write_episodes(tmp_path_factory.mktemp("cli") / "e.h5", episodes=1, frames=5, side=3)


@pytest.mark.parametrize("args, message", [
    (["view", "missing.h5"], "does not exist"),
    (["view", "{eps}", "--port", "70000"], "--port must be in 0..65535"),
    (["view", "{eps}", "--episode", "3"], "--episode 3 is out of range"),
    (["view", "{eps}", "--rollout", "{eps}"], "is an episode file"),
    (["view", "{eps}", "--screenshot", "x.png", "--size", "big"], "--size must look like 1280x800"),
    (["export", "missing.h5", "--format", "npz", "--out", "o"], "does not exist"),
    (["export", "{eps}", "--format", "vtk", "--out", "o", "--stride", "0"], "--stride must be at least 1"),
    (["export", "{eps}", "--format", "npz", "--out", "o", "--predicted"], "--predicted needs a rollout file"),
    (["export", "{eps}", "--format", "npz", "--out", "o", "--episodes", "4"], "out of range"),
    (["export", "{eps}", "--format", "lagrangebench", "--out", "o", "--frames", "2"], "no accelerations"),
    (["import", "nowhere", "--scene", "s.yaml", "--out", "x.h5"], "does not exist"),
    (["import", ".", "--scene", "{eps}", "--out", "x.h5", "--scale", "-1"], "--scale must be positive"),
])
def test_bad_input_gives_one_clear_line(tmp_path, episodes, args, message, capsys, monkeypatch):
    # in-process (the subprocess form above is the same entry point): an exception would fail the test
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("FLUIDMANIP_DEBUG", raising=False)  # an in-process `--debug` run earlier in the session sets it
    code = main([a.replace("{eps}", str(episodes)) for a in args])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("error: ") and message in err and err.count("\n") == 1, err
    assert not any(tmp_path.iterdir()), "nothing is written on bad input"
