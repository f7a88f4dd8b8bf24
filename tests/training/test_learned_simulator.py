"""The learned-simulator path: integrator, oracle rollouts, train -> checkpoint -> resume -> rollout -> evaluate, DDP."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from fluidmanip.data.episodes import EpisodeFile
from fluidmanip.integrator import acceleration, next_position
from fluidmanip.models.mlp import Normalizer
from fluidmanip.rollout import rollout
from fluidmanip.simulator import GraphSettings, LearnedSimulator
from fluidmanip import checkpoint as checkpoints
from fluidmanip.training.train_config import TrainConfig
from fluidmanip.training.train import learning_rate, train
from learned_fixtures import counting_optimizer_steps, small_config


def test_integrator_round_trip(rng):
    x = rng.normal(size=(4, 50, 3))
    a = acceleration(x[2], x[1], x[0])
    np.testing.assert_allclose(next_position(x[1], x[0], a), x[2], atol=1e-12)


class Oracle(torch.nn.Module):
    """Returns the ground truth's normalized accelerations, one frame per call."""

    def __init__(self, truth: np.ndarray, start: int):
        super().__init__()
        self.truth = torch.as_tensor(truth, dtype=torch.float64)
        self.t = start
        self.target = Normalizer(3)
        self.target.set(torch.tensor([1e-5, -2e-5, 3e-5]), torch.tensor([2e-4, 3e-4, 5e-4]))

    def forward(self, g):
        a = acceleration(self.truth[self.t + 1], self.truth[self.t], self.truth[self.t - 1]).float()
        assert g.num_liquid == a.shape[0]
        self.t += 1
        return self.target(a)


def test_oracle_reproduces_ground_truth(tiny_dataset):
    with EpisodeFile(tiny_dataset) as ef:
        ep = ef.load(0)
    sim = LearnedSimulator(Oracle(ep.positions, 5), GraphSettings(0.009, 0.0144))
    sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects])
    pred, _ = rollout(sim, ep.positions, ep.poses)
    np.testing.assert_allclose(pred, ep.positions, atol=2e-6, rtol=0)
    assert np.abs(ep.positions[-1] - ep.positions[5]).max() > 0.01  # the liquid did move


def test_learning_rate_decays_from_init_to_final():
    cfg = TrainConfig(train=("x",), steps=100)
    assert learning_rate(cfg, 0) == pytest.approx(1e-4)
    assert learning_rate(cfg, 100) == pytest.approx(1e-6)
    assert learning_rate(cfg, 50) == pytest.approx(1e-5)


@pytest.mark.slow
def test_train_resume_rollout_evaluate(tiny_dataset, tmp_path, monkeypatch):
    # Bit-exact comparisons need one intra-op thread: multithreaded reductions may sum in another order.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    monkeypatch.setattr(torch, "set_num_threads", lambda n: None)
    try:
        _train_resume_rollout_evaluate(tiny_dataset, tmp_path, monkeypatch)
    finally:
        monkeypatch.undo()
        torch.set_num_threads(threads)


def _train_resume_rollout_evaluate(tiny_dataset, tmp_path, monkeypatch):
    calls = counting_optimizer_steps(monkeypatch)
    cfg_a = small_config(tiny_dataset, tmp_path / "a")
    a = train(cfg_a, progress=False)
    assert a.step == 8 and len(calls) == 8
    # The same run stopped after 4 steps and resumed: the resumed run takes the remaining 4 steps only (a run that
    # ignored the checkpoint and started again with the same seed would end with the same weights, in 8 steps).
    cfg_b = small_config(tiny_dataset, tmp_path / "b")
    calls.clear()
    assert train(cfg_b, progress=False, stop_after=4).step == 4 and len(calls) == 4
    assert checkpoints.load(tmp_path / "b" / "checkpoint.pt")["step"] == 4
    calls.clear()
    b = train(cfg_b, resume=True, progress=False)
    assert b.step == 8 and len(calls) == 4
    # ... and ends bit-identical to the uninterrupted one: weights, optimizer moments and step counts, learning
    # rate, and both random generators (numpy for the windows, torch for the noise).
    ck_a, ck_b = checkpoints.load(a.checkpoint), checkpoints.load(b.checkpoint)
    assert ck_a["step"] == ck_b["step"] == 8
    for k in ck_a["model"]:
        assert torch.equal(ck_a["model"][k], ck_b["model"][k]), k
    oa, ob = ck_a["optimizer"], ck_b["optimizer"]
    assert oa["param_groups"] == ob["param_groups"] and oa["state"].keys() == ob["state"].keys()
    for i in oa["state"]:
        assert oa["state"][i].keys() == ob["state"][i].keys()
        for k in oa["state"][i]:
            assert torch.equal(torch.as_tensor(oa["state"][i][k]), torch.as_tensor(ob["state"][i][k])), (i, k)
    assert float(oa["state"][0]["step"]) == 8
    assert ck_a["rng"][0]["numpy"] == ck_b["rng"][0]["numpy"]
    assert torch.equal(ck_a["rng"][0]["torch"], ck_b["rng"][0]["torch"])
    # The generators did advance: a fresh run's states differ from those after 8 steps.
    fresh_np = np.random.default_rng([cfg_a.seed, 0]).bit_generator.state
    assert ck_a["rng"][0]["numpy"] != fresh_np
    assert not torch.equal(ck_a["rng"][0]["torch"], torch.Generator().manual_seed(cfg_a.seed * 1000).get_state())
    assert ck_a["config"]["latent"] == 16 and ck_a["graph"]["r_liquid"] == pytest.approx(1.8 * 0.006)
    assert (tmp_path / "a" / "config.yaml").exists() and any((tmp_path / "a" / "tensorboard").iterdir())
    # Rollout and evaluation from the command line.
    env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")
    roll = tmp_path / "roll.h5"
    r = subprocess.run([sys.executable, "-m", "fluidmanip.cli", "rollout", "--checkpoint", str(a.checkpoint), "--data",
                        str(tiny_dataset), "--out", str(roll), "--quiet"], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-m", "fluidmanip.cli", "evaluate", str(roll), "--out", str(tmp_path / "report")],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    result = json.loads((tmp_path / "report" / "roll.json").read_text())
    assert len(result["episodes"]) == 2 and np.isfinite(result["chamfer_mm_mean"])
    assert len(result["episodes"][0]["chamfer_curve_mm"]) == 30
    assert result["episodes"][0]["chamfer_curve_mm"][0] == 0.0
    assert (tmp_path / "report" / "roll.png").stat().st_size > 1000
    assert result["episodes"][0]["leak_fraction_ground_truth"] == 0.0  # the ground truth never leaks


def test_checkpoint_errors(tmp_path):
    from fluidmanip.errors import DataError

    with pytest.raises(DataError, match="does not exist"):
        checkpoints.load(tmp_path / "none.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(DataError, match="not a readable"):
        checkpoints.load(bad)


@pytest.mark.slow
def test_ddp_two_cpu_ranks_hold_identical_weights(tiny_dataset, tmp_path):
    cfg = small_config(tiny_dataset, tmp_path / "ddp", steps=4, valid=None, valid_every=0)
    path = tmp_path / "ddp.yaml"
    from fluidmanip.typed_config import dump_yaml

    path.write_text(dump_yaml(cfg))
    script = tmp_path / "check.py"
    script.write_text(
        "import sys, torch, torch.distributed as dist\n"
        "from fluidmanip.typed_config import load_yaml\n"
        "from fluidmanip.training.train_config import TrainConfig\n"
        "from fluidmanip.training.train import train\n"
        "cfg = load_yaml(TrainConfig, sys.argv[1])\n"
        "result = train(cfg, progress=False)\n"
        "flat = torch.cat([p.detach().flatten() for p in result.model.parameters()])\n"
        "torch.save(flat, f'{cfg.out}/rank{dist.get_rank()}.pt')\n"
    )
    env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE", FLUIDMANIP_BACKEND="gloo", OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc-per-node=2", "--master-port=29731",
                        str(script), str(path)], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    a = torch.load(tmp_path / "ddp" / "rank0.pt")
    b = torch.load(tmp_path / "ddp" / "rank1.pt")
    assert torch.equal(a, b)
    # The ranks trained on different windows, so the weights moved from their initial values.
    torch.manual_seed(0)
    from fluidmanip.models.registry import build_model

    init = torch.cat([p.detach().flatten() for p in build_model("full", latent=16, steps=2).parameters()])
    assert not torch.equal(a, init)


@pytest.mark.slow
def test_both_simulators_share_the_contract(tiny_dataset):
    """The same driver runs the ground truth and a learned simulator on one scene."""
    import yaml

    from fluidmanip.groundtruth.solver import PBFSolver
    from fluidmanip.models.registry import build_model
    from fluidmanip.rollout import simulate_scene
    from fluidmanip.scenes.scene_config import build_scene, scene_config_from_dict

    with EpisodeFile(tiny_dataset) as ef:
        cfg = scene_config_from_dict(yaml.safe_load(ef.load(0).attrs["config"]))
    scene = build_scene(cfg, 0.006, 0.003)
    gt = simulate_scene(PBFSolver(), scene, frames=8)
    learned = simulate_scene(LearnedSimulator(build_model("ablated", latent=8, steps=1), GraphSettings(0.009, 0.0144,
                                                                                                     mesh_nodes=False)),
                             scene, frames=8)
    assert gt.shape == learned.shape == (8, len(scene.particles), 3)
    np.testing.assert_array_equal(learned[0], gt[0])  # the same frame 0: the scene is settled once, for both
    assert np.isfinite(learned).all()
