"""HDF5 episodes: schema round trip, resume after interruption, shards, validation."""

import subprocess
import sys

import h5py
import numpy as np
import pytest
import trimesh
import yaml

from fluidmanip.data import episodes as episode_format
from fluidmanip.data import generate
from fluidmanip.errors import DataError
from fluidmanip.groundtruth.params import PBFParams
from fluidmanip.groundtruth.solver import simulate
from fluidmanip.scenes.scene_config import build_scene, load_scene_config


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory, box_container):
    d = tmp_path_factory.mktemp("scene")
    box_container.export(d / "box.stl")
    floor = trimesh.creation.box([0.5, 0.5, 0.02])
    floor.apply_translation([0, 0, -0.01])
    floor.export(d / "slab.obj")
    cfg = {
        "name": "tiny_slosh",
        "frames": 12,
        "settle_frames": 2,
        "objects": [
            {"name": "floor", "mesh": str(d / "slab.obj"), "plane": True},
            {"name": "box", "mesh": str(d / "box.stl"), "kinematic": True, "position": [0, 0, 0.02],
             "motion": {"type": "velocities", "linear": [[0, [0.3, 0, 0]], [6, [-0.3, 0, 0]]], "smoothing": 3}},
        ],
        "liquid": [{"container": "box", "particles": 150}],
    }
    path = d / "tiny.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_round_trip_matches_direct_simulation(tmp_path, scene_file):
    out = tmp_path / "tiny.h5"
    summary = generate.generate(str(scene_file), 2, 3, out, progress=False)
    assert summary["complete"] and summary["simulated"] == 2 and not (tmp_path / "tiny.h5.parts").exists()
    info, problems = episode_format.validate(out)
    assert problems == [] and info["episodes"] == 2 and info["frames"] == [12] and info["particles"] == [150, 150]
    with episode_format.EpisodeFile(out) as ef:
        assert ef.meta["scene"] == "tiny_slosh" and ef.meta["spacing"] == 0.006
        assert ef.meta["solver"]["substeps"] == 4 and ef.meta["generator"]["seed"] == 3
        assert len(ef.f["meshes"]) == 2  # stored once for both episodes
        ep = ef.load(0)
    params = PBFParams()
    scene = build_scene(load_scene_config(scene_file), params.spacing, params.rest_separation)
    np.testing.assert_array_equal(ep.positions, simulate(scene, params))
    np.testing.assert_array_equal(ep.poses, scene.poses)
    assert [o.name for o in ep.objects] == ["floor", "box"] and ep.objects[1].kinematic and ep.objects[0].plane
    v, f = ep.mesh_of(1)
    assert v.shape[1] == 3 and f.shape[1] == 3 and v.dtype == np.float32
    assert yaml.safe_load(ep.attrs["config"])["name"] == "tiny_slosh"
    assert ep.attrs["viscosity"] == pytest.approx(0.01)


@pytest.mark.parametrize("field, value, attr, default", [("viscosity", 0.2, "viscosity", 0.01),
                                                      ("wall_friction", 40.0, "friction", 0.5)])
@pytest.mark.slow
def test_scene_solver_settings_reach_the_solver(tmp_path, scene_file, field, value, attr, default):
    cfg = yaml.safe_load(scene_file.read_text())
    cfg[field] = value
    changed = tmp_path / "changed.yaml"
    changed.write_text(yaml.safe_dump(cfg))
    generate.generate(str(changed), 1, 3, tmp_path / "changed.h5", progress=False)
    generate.generate(str(scene_file), 1, 3, tmp_path / "plain.h5", progress=False)
    with episode_format.EpisodeFile(tmp_path / "changed.h5") as a, episode_format.EpisodeFile(tmp_path / "plain.h5") as b:
        ea, eb = a.load(0), b.load(0)
    assert ea.attrs[attr] == pytest.approx(value) and eb.attrs[attr] == pytest.approx(default)
    assert not np.array_equal(ea.positions, eb.positions)


@pytest.mark.slow
def test_episodes_of_a_changed_family_are_not_resumed(tmp_path, monkeypatch):
    import dataclasses

    from fluidmanip.scenes import families

    out = tmp_path / "t.h5"
    generate.generate("translation", 1, 0, out, frames=2, progress=False)
    assert generate.generate("translation", 1, 0, out, frames=2, progress=False)["simulated"] == 0
    original = families.generate_config
    monkeypatch.setattr(families, "generate_config", lambda *a, **k: dataclasses.replace(original(*a, **k), viscosity=0.3))
    with pytest.raises(DataError, match="another version of scene 'translation'"):
        generate.generate("translation", 2, 0, out, frames=2, progress=False)


@pytest.mark.slow
def test_interrupted_run_resumes(tmp_path, scene_file, monkeypatch):
    out = tmp_path / "r.h5"
    real = generate.simulate_episode

    def crash_on_two(*args):
        if args[2] == 2:
            raise RuntimeError("killed")
        return real(*args)

    monkeypatch.setattr(generate, "simulate_episode", crash_on_two)
    with pytest.raises(RuntimeError):
        generate.generate(str(scene_file), 4, 0, out, progress=False)
    assert not out.exists()
    parts = sorted(p.name for p in (tmp_path / "r.h5.parts").glob("*.h5"))
    assert parts == ["episode_00000.h5", "episode_00001.h5"]
    monkeypatch.setattr(generate, "simulate_episode", real)
    summary = generate.generate(str(scene_file), 4, 0, out, progress=False)
    assert summary["simulated"] == 2 and summary["skipped"] == 2 and summary["complete"]
    with episode_format.EpisodeFile(out) as ef:
        assert ef.names == ["00000", "00001", "00002", "00003"]
    # Nothing to do the third time; more episodes extend the file.
    assert generate.generate(str(scene_file), 4, 0, out, progress=False)["simulated"] == 0
    assert generate.generate(str(scene_file), 5, 0, out, progress=False)["simulated"] == 1
    with pytest.raises(DataError, match="other settings"):
        generate.generate(str(scene_file), 5, 1, out, progress=False)


def assert_same_file(a, b):
    """Two HDF5 files hold the same tree: the same groups and datasets, every array equal in dtype, shape and
    every element, and the same attributes everywhere (the root's, every mesh's and every episode's)."""

    def tree(path):
        items = {}
        with h5py.File(path, "r") as f:
            f.visititems(lambda name, obj: items.__setitem__(name, obj[()] if isinstance(obj, h5py.Dataset) else None))
            attrs = {"/": dict(f.attrs)}
            f.visititems(lambda name, obj: attrs.__setitem__(name, dict(obj.attrs)))
        return items, attrs

    (ia, aa), (ib, ab) = tree(a), tree(b)
    assert sorted(ia) == sorted(ib)
    for name, va in ia.items():
        if va is not None:
            assert va.dtype == ib[name].dtype and va.shape == ib[name].shape, name
            np.testing.assert_array_equal(va, ib[name], err_msg=name)
    assert sorted(aa) == sorted(ab)
    for name in aa:
        assert sorted(aa[name]) == sorted(ab[name]), name
        for k, v in aa[name].items():
            assert np.array_equal(np.asarray(v), np.asarray(ab[name][k])), (name, k)
    return ia


@pytest.fixture(scope="module")
def serial_three(tmp_path_factory, scene_file):
    """Three episodes generated one after another in this process: the reference for shards and workers."""
    out = tmp_path_factory.mktemp("serial") / "serial.h5"
    assert generate.generate(str(scene_file), 3, 0, out, progress=False)["complete"]
    return out


def test_shards_split_and_the_last_merges(tmp_path, scene_file, serial_three):
    out = tmp_path / "s.h5"
    a = generate.generate(str(scene_file), 3, 0, out, shard=(0, 2), progress=False)
    assert a["simulated"] == 2 and not a["complete"] and a["missing"] == [1] and not out.exists()
    b = generate.generate(str(scene_file), 3, 0, out, shard=(1, 2), progress=False)
    assert b["simulated"] == 1 and b["complete"] and out.exists()
    # The merged file is the serial run's, array for array and attribute for attribute.
    items = assert_same_file(out, serial_three)
    assert sum(k.endswith("/positions") for k in items) == 3


@pytest.mark.slow
def test_workers_run_in_parallel_processes(tmp_path, scene_file, serial_three):
    out = tmp_path / "w.h5"
    s = generate.generate(str(scene_file), 3, 0, out, workers=2, progress=False)
    assert s["complete"] and s["simulated"] == 3
    assert_same_file(out, serial_three)


@pytest.mark.slow
def test_shards_and_workers_reproduce_a_serial_run_of_a_family(tmp_path):
    """A scene family draws every episode from its own seed, so an episode written under the wrong index or
    seed shows: shards and parallel workers give the serial run's file exactly."""
    serial, sharded, parallel = tmp_path / "serial.h5", tmp_path / "sharded.h5", tmp_path / "parallel.h5"
    generate.generate("translation", 2, 4, serial, frames=3, progress=False)
    for i in (1, 0):
        generate.generate("translation", 2, 4, sharded, frames=3, shard=(i, 2), progress=False)
    generate.generate("translation", 2, 4, parallel, frames=3, workers=2, progress=False)
    with episode_format.EpisodeFile(serial) as ef:
        eps = [ef.load(n) for n in ef.names]
    assert len(eps) == 2 and not np.array_equal(eps[0].poses, eps[1].poses)
    assert_same_file(sharded, serial)
    assert_same_file(parallel, serial)


def test_foreign_and_corrupt_files_are_rejected(tmp_path):
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.zeros(3)
    with pytest.raises(DataError, match="not a fluidmanip episode file"):
        episode_format.EpisodeFile(foreign)
    corrupt = tmp_path / "corrupt.h5"
    corrupt.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(200))
    with pytest.raises(DataError, match="not a readable HDF5"):
        episode_format.EpisodeFile(corrupt)
    with pytest.raises(DataError, match="does not exist"):
        episode_format.EpisodeFile(tmp_path / "nope.h5")
    r = subprocess.run([sys.executable, "-m", "fluidmanip.cli", "inspect", str(corrupt)], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and r.stderr.startswith("error:")


def test_validation_reports_incomplete_episodes(tmp_path, scene_file):
    out = tmp_path / "v.h5"
    generate.generate(str(scene_file), 1, 0, out, progress=False)
    with h5py.File(out, "a") as f:
        f["episodes"]["00000"].attrs["complete"] = False
    info, problems = episode_format.validate(out)
    assert info["episodes"] == 0 and any("incomplete" in p for p in problems)


@pytest.mark.slow
def test_speed_clamp_is_reported(tmp_path, scene_file):
    fine = generate.generate(str(scene_file), 1, 3, tmp_path / "fine.h5", progress=False)
    assert fine["speed_clamped"] == 0
    slow = generate.generate(str(scene_file), 1, 3, tmp_path / "slow.h5", progress=False, params=PBFParams(max_speed=0.05))
    assert slow["speed_clamped"] > 0
    with episode_format.EpisodeFile(tmp_path / "slow.h5") as ef:
        assert ef.load(0).attrs["speed_clamped"] == slow["speed_clamped"]
