"""The chaos floor and the reference rollout files, on the tiny sloshing-box dataset."""

import h5py
import numpy as np
import pytest

from fluidmanip.errors import ConfigError
from fluidmanip.evaluation.evaluate import evaluate_file
from fluidmanip.graph.build import HISTORY
from fluidmanip.trivial import chaos
from fluidmanip.trivial.registry import REFERENCES, check_model_names, reference_rollouts


def test_chaos_floor_is_zero_for_zero_noise(tiny_dataset, tmp_path):
    path = chaos.chaos_file(tiny_dataset, tmp_path / "c0.h5", frames=20, episodes=[0], noise=0.0)
    r = evaluate_file(path, leaks=False)
    assert r["kind"] == "floor" and r["episodes"][0]["frames"] == 20
    assert r["chamfer_mm_mean"] == 0.0 and r["episodes"][0]["position_rmse_mm"] == 0.0


def test_chaos_floor_grows_from_a_perturbed_start(tiny_dataset, tmp_path):
    path = chaos.chaos_file(tiny_dataset, tmp_path / "c1.h5", frames=20, episodes=[0], noise=0.01)
    with h5py.File(path, "r") as f:
        g = f["episodes"]["00000"]
        reference, perturbed = g["positions"][()], g["predicted"][()]
        assert g.attrs["noise"] == 0.01 and np.isfinite(g.attrs["rerun_vs_recorded_mm"])
        spacing = float(f.attrs["spacing"])
    # Frame 0 moved by the requested noise: per-coordinate std 1 % of the spacing (250 particles x 3: within 15 %).
    assert np.std(perturbed[0] - reference[0]) == pytest.approx(0.01 * spacing, rel=0.15)
    assert evaluate_file(path, leaks=False)["chamfer_mm_mean"] > 0.0


def test_the_perturbation_is_reproducible():
    x = np.zeros((50, 3), np.float32)
    a, b = chaos.perturbed_start(x, 0.006, 0.01, 0, 3), chaos.perturbed_start(x, 0.006, 0.01, 0, 3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, chaos.perturbed_start(x, 0.006, 0.01, 0, 4))


def test_every_reference_writes_a_rollout_file_from_the_same_copied_frames(tiny_dataset, tmp_path):
    paths = reference_rollouts(tiny_dataset, tmp_path, "tiny", frames=15, episodes=[1])
    assert set(paths) == set(REFERENCES) == {"static", "carried", "ballistic", "chaos_floor"}
    with h5py.File(tiny_dataset, "r") as f:
        truth = f["episodes"]["00001"]["positions"][:15]
    for name, path in paths.items():
        r = evaluate_file(path, leaks=False)
        assert r["kind"] == REFERENCES[name].kind.value and r["episodes"][0]["episode"] == "00001"
        with h5py.File(path, "r") as f:
            g = f["episodes"]["00001"]
            pred = g["predicted"][()]
            assert g.attrs["model"] == name and pred.shape == truth.shape
            if name != "chaos_floor":  # the floor's reference is its own rerun
                np.testing.assert_array_equal(g["positions"][()], truth)
                np.testing.assert_array_equal(pred[:HISTORY + 1], truth[:HISTORY + 1])
    # The box moves and holds the liquid: carrying it beats leaving it behind.
    static = evaluate_file(paths["static"], leaks=False)["chamfer_mm_mean"]
    assert evaluate_file(paths["carried"], leaks=False)["chamfer_mm_mean"] < static
    mtime = paths["static"].stat().st_mtime_ns
    reference_rollouts(tiny_dataset, tmp_path, "tiny", frames=15, episodes=[1], names=["static"])
    assert paths["static"].stat().st_mtime_ns == mtime  # kept, not redone


def test_teacher_forced_references_skip_the_floor(tiny_dataset, tmp_path):
    paths = reference_rollouts(tiny_dataset, tmp_path, "one", frames=12, episodes=[0], teacher_forced=True)
    assert set(paths) == {"static", "carried", "ballistic"}
    with h5py.File(paths["static"], "r") as f:
        assert bool(f["episodes"]["00000"].attrs["teacher_forced"])


def test_models_cannot_take_a_references_name():
    with pytest.raises(ConfigError, match="'static' is a reference's"):
        check_model_names(["full", "static"])
    check_model_names(["full", "gns"])
    with pytest.raises(ConfigError, match="unknown reference"):
        reference_rollouts("x.h5", "out", "s", names=["stationary"])
