"""Which term holds the liquid (fluidmanip.experiments.terms, benchmarks/terms.py): the terms' means add up to the
step's mean ``a - g``, a non-pairwise network is refused, and the benchmark prints, writes and refuses bad input."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from fluidmanip.data.episodes import EpisodeFile
from fluidmanip.experiments.terms import term_means
from fluidmanip.graph.build import HISTORY
from fluidmanip.models.registry import build_model
from fluidmanip.simulator import GraphSettings, LearnedSimulator

ROOT = Path(__file__).resolve().parents[2]


def _sim(ep, gravity, pairwise=True):
    torch.manual_seed(0)
    kw = dict(pairwise=True, wall_force="normal", bounded_drag=True, acceleration_skip=4) if pairwise else {}
    m = build_model("full", latent=16, steps=2, layers=1, liquid_dim=12, ll_dim=7, ol_dim=12, **kw)
    m.target.set(torch.tensor([1e-4, -2e-4, 2.7e-3]), torch.tensor([8e-4, 9e-4, 1.7e-3]))
    with torch.no_grad():
        for p in m.parameters():
            p.add_(0.05 * torch.randn_like(p))
    settings = GraphSettings(r_liquid=0.009, r_object=0.012, invariant=True, surface_velocity=True, gravity=gravity,
                             signed_walls=True)
    sim = LearnedSimulator(m, settings)
    sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects],
                   [o.plane for o in ep.objects])
    return sim


def test_the_terms_add_up_to_the_mean_step_in_the_container_frame(tiny_dataset):
    with EpisodeFile(tiny_dataset) as ef:
        ep = ef.load(0)
        gravity = tuple(float(c) for c in np.asarray(ef.meta["gravity"]) * ef.meta["dt"] ** 2)
    k = [o.name for o in ep.objects].index("box")
    sim = _sim(ep, gravity)
    t = 12
    r = term_means(sim, ep.positions[t - HISTORY:t + 1], ep.poses[t - HISTORY + 1:t + 2], k, ep.mesh_of(k)[0])
    assert r["particles"] > 0 and {"pairs", "push", "drag", "hold", "skip", "total"} <= set(r)
    parts = sum(np.array(r[key]) for key in ("pairs", "push", "drag", "hold", "skip"))
    np.testing.assert_allclose(parts, r["total"], atol=1e-9)
    assert np.linalg.norm(r["gravity"]) == pytest.approx(np.linalg.norm(gravity))
    with pytest.raises(ValueError, match="need a pairwise network"):
        term_means(_sim(ep, gravity, pairwise=False), ep.positions[t - HISTORY:t + 1], ep.poses[t - HISTORY + 1:t + 2],
                   k, ep.mesh_of(k)[0])


def test_the_benchmark_prints_and_writes_the_table(tiny_dataset, tmp_path, capsys):
    import importlib.util

    spec = importlib.util.spec_from_file_location("terms_bench", ROOT / "benchmarks" / "terms.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    ckpt = ROOT / "fluidmanip" / "assets" / "demo_model.pt"
    base = [str(ckpt), str(tiny_dataset), "--container", "box"]
    assert bench.main(base + ["--frames", "8,12", "--out", str(tmp_path / "t.json")]) == 0
    out = capsys.readouterr().out
    assert "| 8 |" in out and "| 12 |" in out and "| gravity |" in out and "| total |" in out
    rows = json.loads((tmp_path / "t.json").read_text())["rows"]
    assert [r["frame"] for r in rows] == [8, 12]
    for args, message in ((["--frames", "2"], "--frames must lie in 5 .."), (["--frames", "x"], "comma-separated integers"),
                          (["--episode", "9"], "out of range"), (["--rollout", str(tmp_path / "none.h5")], "does not exist"),
                          (["--rollout", str(tiny_dataset)], "has no predicted frames")):
        assert bench.main(base + args) == 2
        assert message in capsys.readouterr().err
    assert bench.main([str(ckpt), str(tiny_dataset), "--container", "cup"]) == 2
    assert "has no object 'cup'" in capsys.readouterr().err
