"""The Python API (`import fluidmanip as fm`): one contract for both simulators, the same frame 0, and the
README's example run as written."""

import re
from pathlib import Path

import numpy as np
import pytest

import fluidmanip as fm
from fluidmanip.data.episodes import EpisodeFile

ROOT = Path(__file__).resolve().parents[1]


def _tiny_scene_file(tiny_dataset) -> Path:
    (path,) = Path(tiny_dataset).parent.glob("*.yaml")
    return path


def test_top_level_names():
    for name in ("scene", "GroundTruth", "LearnedSimulator", "simulate", "load_episodes", "chamfer"):
        assert callable(getattr(fm, name)), name
    assert hasattr(fm.LearnedSimulator, "from_checkpoint")
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        fm.simulat  # noqa: B018


@pytest.mark.slow
def test_scene_and_ground_truth_reproduce_a_generated_episode(tiny_dataset):
    """fm.scene settles once (the shared step); fm.GroundTruth then runs bit for bit what `generate` stored for the
    same scene file, seed and episode, which settled inside the solver instead."""
    with EpisodeFile(tiny_dataset) as ef:
        stored = ef.load(1).positions
    scene = fm.scene(_tiny_scene_file(tiny_dataset), seed=0, episode=1)
    assert scene.settle_frames == 0 and scene.velocities is not None
    np.testing.assert_array_equal(fm.simulate(fm.GroundTruth(), scene), stored)
    # settling twice changes nothing
    assert fm.scene(_tiny_scene_file(tiny_dataset), seed=0, episode=1).particles.tobytes() == scene.particles.tobytes()


@pytest.mark.slow
def test_both_simulators_start_from_the_same_frame_0(tiny_dataset):
    """A scene that still needs settling: the learned simulator gets the ground truth's frame 0, not the seeded liquid."""
    from fluidmanip.models.registry import build_model
    from fluidmanip.simulator import GraphSettings

    seeded = fm.scene(_tiny_scene_file(tiny_dataset), seed=0, episode=0, frames=3, settle_liquid=False)
    assert seeded.settle_frames > 0
    truth = fm.simulate(fm.GroundTruth(), seeded)
    model = fm.LearnedSimulator(build_model("ablated", latent=8, steps=1), GraphSettings(0.009, 0.0144, mesh_nodes=False))
    learned = fm.simulate(model, seeded, frames=2)
    assert truth.shape == (3, len(seeded.particles), 3) and learned.shape == (2, len(seeded.particles), 3)
    np.testing.assert_array_equal(learned[0], truth[0])
    assert np.abs(truth[0] - seeded.particles).max() > 1e-4  # settling moved the liquid: the check above has teeth


def test_both_simulators_settle_a_small_scene_to_the_same_frame_0():
    """The fast counterpart on a scene built in code: a 75-particle block seeded 2 mm above a floor, one damped
    settling frame. The learned simulator's frame 0 is the ground truth's settled liquid, not the seeded one."""
    import trimesh

    from fluidmanip.models.registry import build_model
    from fluidmanip.scenes.scene import ObjectType, Scene, SceneObject
    from fluidmanip.scenes.seeding import lattice
    from fluidmanip.simulator import GraphSettings

    s = 0.006
    pts = lattice([0.0, 0.0, 0.005], [5 * s, 5 * s, 0.005 + 3 * s], s).astype(np.float32)
    floor = trimesh.creation.box([0.5, 0.5, 0.02])
    floor.apply_translation([0, 0, -0.01])
    obj = SceneObject("floor", "floor", np.asarray(floor.vertices, np.float32), np.asarray(floor.faces, np.int32),
                      ObjectType.STATIONARY, True)
    poses = np.zeros((3, 1, 7))
    poses[..., 6] = 1.0
    seeded = Scene("block", (obj,), poses, pts, settle_frames=1)
    truth = fm.simulate(fm.GroundTruth(), seeded)
    model = fm.LearnedSimulator(build_model("ablated", latent=8, steps=1), GraphSettings(0.009, 0.0144, mesh_nodes=False))
    learned = fm.simulate(model, seeded, frames=2)
    assert truth.shape == (3, len(pts), 3) and learned.shape == (2, len(pts), 3)
    np.testing.assert_array_equal(learned[0], truth[0])
    assert np.abs(truth[0] - pts).max() > 1e-3  # settling dropped the block onto the floor: the check has teeth
    # Settled once outside (as fm.scene does), the ground truth runs bit for bit what it runs settling inside.
    from fluidmanip.groundtruth.settling import settle

    settled = settle(seeded)
    assert settled.settle_frames == 0 and settled.velocities is not None
    np.testing.assert_array_equal(fm.simulate(fm.GroundTruth(), settled), truth)


def test_load_episodes(tiny_dataset):
    eps = fm.load_episodes(tiny_dataset)
    with EpisodeFile(tiny_dataset) as ef:
        assert [e.name for e in eps] == ef.names
        np.testing.assert_array_equal(eps[1].poses, ef.load(1).poses)


def _readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python API"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.mark.slow
def test_readme_python_api_example_runs_as_written(monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    exec(compile(_readme_example(), "README.md", "exec"), {})
    assert "Chamfer" in capsys.readouterr().out
