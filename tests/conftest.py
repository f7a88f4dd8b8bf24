import os
import pathlib
import sys

sys.path.insert(0, os.path.dirname(__file__))

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np
import pytest
import trimesh


@pytest.fixture(scope="session")
def box_container():
    """Open-topped box, 10 cm outer, 4 mm walls, origin at the centre of its bottom face."""
    outer = trimesh.creation.box([0.1, 0.1, 0.1])
    outer.apply_translation([0, 0, 0.05])
    inner = trimesh.creation.box([0.092, 0.092, 0.1])
    inner.apply_translation([0, 0, 0.054])
    return trimesh.boolean.difference([outer, inner], engine="manifold")


@pytest.fixture(scope="session")
def closed_box():
    """Closed hollow box (cavity 8.2 cm, 4 mm walls) centred on its origin."""
    outer = trimesh.creation.box([0.09, 0.09, 0.09])
    inner = trimesh.creation.box([0.082, 0.082, 0.082])
    return trimesh.boolean.difference([outer, inner], engine="manifold")


@pytest.fixture
def rng():
    return np.random.default_rng(0)


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """Two 30-frame episodes of a sloshing box (file meshes), generated once."""
    from fluidmanip.data.generate import generate
    from learned_fixtures import write_tiny_scene

    cached = os.environ.get("FLUIDMANIP_TEST_TINY_DATASET")  # made once by `make mutants` for all its runs
    if cached and os.path.isfile(cached):
        return pathlib.Path(cached)
    d = tmp_path_factory.mktemp("tiny")
    scene = write_tiny_scene(d)
    generate(str(scene), 2, 0, d / "tiny.h5", progress=False)
    return d / "tiny.h5"


@pytest.fixture
def one_thread(monkeypatch):
    """One intra-op torch thread for bit-exact comparisons of runs; code under test cannot change it."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    monkeypatch.setattr(torch, "set_num_threads", lambda n: None)
    yield
    monkeypatch.undo()
    torch.set_num_threads(threads)
