"""Rollout files and their checks on the tiny dataset with a coasting model (nothing trained): what a file records,
which outputs and episodes are refused, lengths, non-finite predictions, and which rollout files can be scored."""

import shutil

import h5py
import numpy as np
import pytest
import torch

from fluidmanip.data.episodes import EpisodeFile
from fluidmanip.errors import ConfigError, DataError, NonFiniteError
from fluidmanip.models.mlp import Normalizer
from fluidmanip.rollout import (PredictorKind, check_output, check_rollout_file, one_step, open_rollouts, predictor_kind,
                                rollout, rollout_file, same_file, simulate_scene)
from fluidmanip.simulator import GraphSettings, LearnedSimulator


class Coast(torch.nn.Module):
    def __init__(self, blow_up_after: int | None = None):
        super().__init__()
        self.target = Normalizer(3)
        self.w = torch.nn.Parameter(torch.zeros(()))
        self.calls, self.blow_up_after = 0, blow_up_after

    def forward(self, g):
        self.calls += 1
        out = torch.zeros((g.num_liquid, 3))
        if self.blow_up_after is not None and self.calls > self.blow_up_after:
            out[:2] = float("nan")
        return out + 0.0 * self.w


def _sim(ep, model=None):
    sim = LearnedSimulator(model or Coast(), GraphSettings(0.009, 0.0144))
    sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects])
    return sim


@pytest.fixture(scope="module")
def episode(tiny_dataset):
    with EpisodeFile(tiny_dataset) as ef:
        return ef.load(0)


def test_predictor_kind_reads_strings_bytes_and_old_files():
    assert predictor_kind({}) is PredictorKind.LEARNED
    assert predictor_kind({"kind": "trivial"}) is PredictorKind.TRIVIAL
    assert predictor_kind({"kind": b"floor"}) is PredictorKind.FLOOR
    with pytest.raises(ValueError):
        predictor_kind({"kind": "nonsense"})


def test_frames_cap_the_rollout_and_must_be_positive(episode):
    sim = _sim(episode)
    x, u = episode.positions, episode.poses
    short, ms = rollout(sim, x, u, frames=9)
    assert short.shape == (9,) + x.shape[1:] and short.dtype == np.float32 and ms >= 0
    full, _ = rollout(sim, x, u)
    np.testing.assert_array_equal(full[:9], short)
    assert rollout(sim, x, u, frames=10 * len(x))[0].shape[0] == len(x)  # capped at the episode's length
    forced = one_step(sim, x, u, frames=8)
    assert forced.shape == (8,) + x.shape[1:] and forced.dtype == np.float32
    for run in (lambda: rollout(sim, x, u, frames=1)[0], lambda: one_step(sim, x, u, frames=1)):
        one = run()  # one frame: the first, copied
        assert one.shape == (1,) + x.shape[1:] and np.array_equal(one[0], x[0])
    for bad in (0, -3):
        with pytest.raises(ConfigError, match=f"frames must be at least 1, got {bad}"):
            rollout(sim, x, u, frames=bad)
        with pytest.raises(ConfigError):
            one_step(sim, x, u, frames=bad)


def test_a_prediction_that_turns_non_finite_stops_only_when_asked(episode):
    x, u = episode.positions, episode.poses
    with pytest.raises(NonFiniteError, match=f"non-finite at frame 8: 2 of {x.shape[1]} particles"):
        rollout(_sim(episode, Coast(blow_up_after=2)), x, u, stop_nonfinite=True)
    kept, _ = rollout(_sim(episode, Coast(blow_up_after=2)), x, u)
    assert np.isfinite(kept[:8]).all() and np.isnan(kept[8, :2]).all() and np.isfinite(kept[8, 2:]).all()
    with pytest.raises(NonFiniteError, match="non-finite at frame 7"):
        one_step(_sim(episode, Coast(blow_up_after=1)), x, u, stop_nonfinite=True)
    assert np.isnan(one_step(_sim(episode, Coast(blow_up_after=1)), x, u)[7, :2]).all()


def test_simulate_scene_runs_any_simulator_from_frame_0():
    from fluidmanip.scenes.scene import Scene
    from fluidmanip.state import State

    class Still:
        def init(self, scene):
            return State(np.asarray(scene.particles), np.zeros_like(scene.particles), scene.poses[0], 0)

        def step(self, state, controls):
            return State(state.positions + 1.0, state.velocities, controls, state.frame + 1)

    scene = Scene("s", (), np.zeros((4, 0, 7)), np.zeros((2, 3), np.float32), settle_frames=0)
    out = simulate_scene(Still(), scene, 3)
    assert out.shape == (3, 2, 3) and out[:, 0, 0].tolist() == [0.0, 1.0, 2.0]


def test_rollout_file_records_the_run(episode, tiny_dataset, tmp_path):
    sim = _sim(episode)
    out = rollout_file(sim, tiny_dataset, tmp_path / "r.h5", checkpoint="ck.pt", model_name="coast", episodes=[1],
                       frames=12, progress=False, kind=PredictorKind.TRIVIAL)
    with EpisodeFile(tiny_dataset) as ef:
        src = ef.load(1)
        names = ef.names
    with open_rollouts(out) as f:
        assert f.attrs["format"] == "fluidmanip.rollouts" and f.attrs["source"] == str(tiny_dataset)
        assert list(f["episodes"]) == [names[1]]
        g = f["episodes"][names[1]]
        assert g.attrs["model"] == "coast" and g.attrs["checkpoint"] == "ck.pt" and g.attrs["kind"] == "trivial"
        assert not bool(g.attrs["teacher_forced"]) and g.attrs["ms_per_step"] >= 0.0
        assert g["predicted"].shape == (12,) + src.positions.shape[1:]
        np.testing.assert_array_equal(g["positions"][()], src.positions[:12])
        np.testing.assert_array_equal(g["poses"][()], src.poses[:12])
        np.testing.assert_array_equal(g["predicted"][()], rollout(_sim(src), src.positions, src.poses, 12)[0])
        for k in ("seed", "config", "scene"):
            if k in src.attrs:
                assert g.attrs[k] == src.attrs[k]
    check_rollout_file(out)
    forced = rollout_file(sim, tiny_dataset, tmp_path / "f.h5", progress=False, teacher_forced=True)
    with open_rollouts(forced) as f:
        assert sorted(f["episodes"]) == names
        g = f["episodes"][names[0]]
        assert bool(g.attrs["teacher_forced"]) and np.isnan(g.attrs["ms_per_step"]) and g.attrs["kind"] == "learned"


def test_outputs_that_would_destroy_inputs_are_refused(episode, tiny_dataset, tmp_path):
    data = tmp_path / "data.h5"
    shutil.copy(tiny_dataset, data)
    (tmp_path / "ck.pt").write_bytes(b"weights")
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(DataError, match="is the --data file"):
        check_output(data, data)
    with pytest.raises(DataError, match="is the --checkpoint file"):
        check_output(tmp_path / "ck.pt", data, tmp_path / "ck.pt")
    with pytest.raises(DataError, match="is a folder"):
        check_output(tmp_path, data)
    with pytest.raises(DataError, match="exists and is not a rollout file"):
        check_output(tmp_path / "notes.txt", data)
    check_output(tmp_path / "new.h5", data, tmp_path / "ck.pt")  # a new file is fine
    out = rollout_file(_sim(episode), data, tmp_path / "r.h5", frames=8, progress=False)
    check_output(out, data)  # an earlier rollout file is replaced
    (tmp_path / "link.h5").symlink_to(data)
    assert same_file(tmp_path / "link.h5", data) and not same_file(out, data)
    assert same_file(tmp_path / "x" / ".." / "missing.h5", tmp_path / "missing.h5")
    with pytest.raises(DataError, match="is the --data file"):
        rollout_file(_sim(episode), data, tmp_path / "link.h5", progress=False)
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_episode_choices_are_checked(episode, tiny_dataset, tmp_path):
    sim = _sim(episode)
    with pytest.raises(DataError, match=r"has 2 complete episode\(s\); episode position\(s\) 2, -1 are out of range \(use 0 \.\. 1\)"):
        rollout_file(sim, tiny_dataset, tmp_path / "r.h5", episodes=[0, 2, -1], progress=False)
    with pytest.raises(ConfigError, match="lists no episode"):
        rollout_file(sim, tiny_dataset, tmp_path / "r.h5", episodes=[], progress=False)
    empty = tmp_path / "empty.h5"
    shutil.copy(tiny_dataset, empty)
    with h5py.File(empty, "a") as f:
        for g in f["episodes"].values():
            g.attrs["complete"] = False
    with pytest.raises(DataError, match="holds no complete episode; nothing to roll out"):
        rollout_file(sim, empty, tmp_path / "r.h5", progress=False)
    assert not (tmp_path / "r.h5").exists()


@pytest.mark.parametrize("breaker, message", [
    (lambda g: g.__delitem__("predicted"), "lacks positions, poses or predicted"),
    (lambda g: g.__delitem__("poses"), "lacks positions, poses or predicted"),
    (lambda g: g["positions"].__setitem__((4, 1, 2), np.nan), "non-finite positions (first at frame 4)"),
    (lambda g: (g.__delitem__("predicted"), g.create_dataset("predicted", data=np.zeros((12, 3, 3), np.float32))), "predicts (12, 3, 3) but records"),
    (lambda g: g["predicted"].__setitem__((9, 0, 0), np.nan), "non-finite predicted (first at frame 9)"),
    (lambda g: g["poses"].__setitem__((3, 0, 0), np.inf), "non-finite poses (first at frame 3)"),
])
def test_rollout_files_that_cannot_be_scored(episode, tiny_dataset, tmp_path, breaker, message):
    out = rollout_file(_sim(episode), tiny_dataset, tmp_path / "r.h5", frames=12, episodes=[0], progress=False)
    with h5py.File(out, "a") as f:
        breaker(f["episodes"][sorted(f["episodes"])[0]])
    with pytest.raises(DataError) as err:
        check_rollout_file(out)
    assert message in str(err.value)


def test_a_rollout_too_short_to_predict_anything_cannot_be_scored(episode, tiny_dataset, tmp_path):
    out = rollout_file(_sim(episode), tiny_dataset, tmp_path / "r.h5", frames=6, episodes=[0], progress=False)
    with pytest.raises(DataError, match=r"has 6 frames, none predicted \(the first 6 are copied\); roll out at least 7"):
        check_rollout_file(out)
    with h5py.File(out, "a") as f:
        for g in f["episodes"].values():
            g.attrs["complete"] = False
    with pytest.raises(DataError, match="holds no complete episode; nothing to evaluate"):
        check_rollout_file(out)
    check_rollout_file(rollout_file(_sim(episode), tiny_dataset, tmp_path / "s.h5", frames=7, episodes=[0], progress=False))
    with pytest.raises(DataError):
        check_rollout_file(tiny_dataset)  # an episode file is no rollout file


def test_rollout_file_hands_the_simulator_each_episodes_objects_and_its_options(episode, tiny_dataset, tmp_path):
    """The meshes with their kinematic and floor flags go to the simulator; checkpoint and model name default to
    empty; the checkpoint is never overwritten; stop_nonfinite and frames reach both kinds of run."""
    sim = _sim(episode)
    sim.meshes = None
    out = rollout_file(sim, tiny_dataset, tmp_path / "r.h5", frames=7, progress=False)
    assert sim.meshes.kinematic.tolist() == [o.kinematic for o in episode.objects] == [False, True]
    assert sim.meshes.planes.tolist() == [o.plane for o in episode.objects] == [True, False]
    with open_rollouts(out) as f:
        g = f["episodes"][sorted(f["episodes"])[0]]
        assert g.attrs["model"] == "" and g.attrs["checkpoint"] == "" and g["predicted"].shape[0] == 7
        np.testing.assert_allclose(f.attrs["gravity"], tiny_gravity(tiny_dataset))
    ck = tmp_path / "ck.pt"
    ck.write_bytes(b"weights")
    with pytest.raises(DataError, match="is the --checkpoint file"):
        rollout_file(sim, tiny_dataset, ck, checkpoint=str(ck), progress=False)
    assert ck.read_bytes() == b"weights"
    forced = rollout_file(sim, tiny_dataset, tmp_path / "f.h5", frames=8, teacher_forced=True, progress=False)
    with open_rollouts(forced) as f:
        assert all(g["predicted"].shape[0] == 8 for g in f["episodes"].values())
    for teacher_forced in (False, True):
        blow = _sim(episode, Coast(blow_up_after=1))
        kept = rollout_file(blow, tiny_dataset, tmp_path / f"nan-{teacher_forced}.h5", teacher_forced=teacher_forced,
                            progress=False)  # by default the NaN are written, for a suite's tables to show
        with open_rollouts(kept) as f:
            assert np.isnan(f["episodes"][sorted(f["episodes"])[0]]["predicted"][()]).any()
        target = tmp_path / f"stop-{teacher_forced}.h5"
        with pytest.raises(NonFiniteError):
            rollout_file(_sim(episode, Coast(blow_up_after=1)), tiny_dataset, target, teacher_forced=teacher_forced,
                         progress=False, stop_nonfinite=True)
        assert not target.exists()


def tiny_gravity(path):
    with EpisodeFile(path) as ef:
        return np.asarray(ef.meta["gravity"], np.float64)


def test_a_broken_episode_is_refused_naming_the_file(episode, tiny_dataset, tmp_path):
    broken = tmp_path / "broken.h5"
    shutil.copy(tiny_dataset, broken)
    with h5py.File(broken, "a") as f:
        del f["episodes"][sorted(f["episodes"])[1]]["poses"]
    with pytest.raises(DataError) as err:
        rollout_file(_sim(episode), broken, tmp_path / "r.h5", progress=False)
    assert str(err.value).startswith(f"{broken}: ") and "poses" in str(err.value)
    assert not (tmp_path / "r.h5").exists()
