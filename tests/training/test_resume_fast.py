"""The fast loop's resume check (the end-to-end train -> resume -> rollout -> evaluate run is marked slow): a tiny
run stopped after 1 of 3 steps and resumed takes the remaining 2 optimizer steps only and ends bit-identical to the
uninterrupted run, optimizer moments and random generators included."""

import torch

from fluidmanip import checkpoint as checkpoints
from fluidmanip.training.train import train
from learned_fixtures import counting_optimizer_steps, small_config


def test_resume_continues_where_the_run_stopped(tiny_dataset, tmp_path, monkeypatch):
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # bit-exact comparisons: one intra-op thread
    calls = counting_optimizer_steps(monkeypatch)
    monkeypatch.setattr(torch, "set_num_threads", lambda n: None)
    try:
        kw = dict(latent=8, processor_steps=1, steps=3, batch_size=1, stats_samples=2, checkpoint_every=1,
                  valid_every=0, log_every=1)
        a = train(small_config(tiny_dataset, tmp_path / "a", **kw), progress=False)
        assert a.step == 3 and len(calls) == 3
        cfg_b = small_config(tiny_dataset, tmp_path / "b", **kw)
        calls.clear()
        assert train(cfg_b, progress=False, stop_after=1).step == 1 and len(calls) == 1
        calls.clear()
        b = train(cfg_b, resume=True, progress=False)
        assert b.step == 3 and len(calls) == 2  # a run that ignored the checkpoint would take 3
    finally:
        monkeypatch.undo()
        torch.set_num_threads(threads)
    ck_a, ck_b = checkpoints.load(a.checkpoint), checkpoints.load(b.checkpoint)
    assert ck_a["step"] == ck_b["step"] == 3
    for k in ck_a["model"]:
        assert torch.equal(ck_a["model"][k], ck_b["model"][k]), k
    oa, ob = ck_a["optimizer"], ck_b["optimizer"]
    assert float(oa["state"][0]["step"]) == float(ob["state"][0]["step"]) == 3
    for i in oa["state"]:
        for k in oa["state"][i]:
            assert torch.equal(torch.as_tensor(oa["state"][i][k]), torch.as_tensor(ob["state"][i][k])), (i, k)
    assert ck_a["rng"][0]["numpy"] == ck_b["rng"][0]["numpy"]
    assert torch.equal(ck_a["rng"][0]["torch"], ck_b["rng"][0]["torch"])


def test_resume_refuses_optimizer_moments_in_another_order(tiny_dataset, tmp_path):
    """Adam's saved moments are matched to parameters by position: a checkpoint whose moments no longer fit the
    parameters' shapes (a model that registers its parameters in another order) is refused with one clear line
    instead of failing inside ``Adam.step``."""
    import pytest

    from fluidmanip.errors import ConfigError

    cfg = small_config(tiny_dataset, tmp_path / "run", latent=8, processor_steps=1, steps=2, batch_size=1,
                       stats_samples=2, checkpoint_every=1, valid_every=0, log_every=1)
    path = train(cfg, progress=False, stop_after=1).checkpoint
    ck = checkpoints.load(path)
    state = ck["optimizer"]["state"]
    shapes = {i: tuple(s["exp_avg"].shape) for i, s in state.items()}
    i, j = next((i, j) for i in shapes for j in shapes if shapes[i] != shapes[j])
    state[i], state[j] = state[j], state[i]
    torch.save(ck, path)
    with pytest.raises(ConfigError, match="optimizer moments of shape"):
        train(cfg, resume=True, progress=False)


def test_full_model_registers_its_skip_maps_in_the_saved_order():
    """The liquid skip map comes before the wall map, the order of every checkpoint written with linear_skip."""
    from fluidmanip.models.registry import build_model

    names = [n for n, _ in build_model("full", latent=8, steps=1, linear_skip=True).named_parameters()
             if n.startswith("skip.")]
    assert names == ["skip.liquid.weight", "skip.ol.weight"]
