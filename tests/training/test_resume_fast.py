"""The fast loop's resume check (the end-to-end train -> resume -> rollout -> evaluate run is marked slow): a tiny
run stopped after 1 of 3 steps and resumed takes the remaining 2 optimizer steps only and ends bit-identical to the
uninterrupted run, optimizer moments and random generators included."""

import torch

from fluidmanip import checkpoint as checkpoints
from fluidmanip.training.train import train
from learned_fixtures import counting_optimizer_steps, small_config, swap_two_moments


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

    from fluidmanip.errors import ConfigError, DataError

    cfg = small_config(tiny_dataset, tmp_path / "run", latent=8, processor_steps=1, steps=2, batch_size=1,
                       stats_samples=2, checkpoint_every=1, valid_every=0, log_every=1)
    path = train(cfg, progress=False, stop_after=1).checkpoint
    swap_two_moments(path)
    with pytest.raises(ConfigError, match="optimizer moments of shape"):
        train(cfg, resume=True, progress=False)


def test_full_model_registers_its_skip_maps_in_the_saved_order():
    """The liquid skip map comes before the wall map, the order of every checkpoint written with linear_skip."""
    from fluidmanip.models.registry import build_model

    names = [n for n, _ in build_model("full", latent=8, steps=1, linear_skip=True).named_parameters()
             if n.startswith("skip.")]
    assert names == ["skip.liquid.weight", "skip.ol.weight"]


def test_init_from_starts_a_new_run_from_a_checkpoints_matching_tensors(tiny_dataset, tmp_path, monkeypatch):
    """A warm start copies every tensor of the same name and shape (weights and normalizers), leaves the others
    fresh, starts the optimizer and the step count at 0, and refuses a checkpoint it shares nothing with before
    writing anything."""
    import pytest

    from fluidmanip.errors import ConfigError, DataError
    from fluidmanip.training.train import warm_start

    kw = dict(latent=8, processor_steps=1, batch_size=1, stats_samples=2, checkpoint_every=1, valid_every=0, log_every=1)
    a = train(small_config(tiny_dataset, tmp_path / "a", steps=2, **kw), progress=False)
    saved = checkpoints.load(a.checkpoint)["model"]
    calls = counting_optimizer_steps(monkeypatch)
    seen = {}
    real = warm_start

    def spy(model, *args, **kwargs):  # the call exactly as train makes it, defaults included
        out = real(model, *args, **kwargs)
        if kwargs.get("apply", args[2] if len(args) > 2 else True):
            seen.update({k: v.clone() for k, v in model.state_dict().items()})
            seen_counts.append(out)
        return out

    seen_counts = []

    monkeypatch.setattr("fluidmanip.training.train.warm_start", spy)
    # One processor block more: the second block's tensors have no counterpart and stay fresh.
    b = train(small_config(tiny_dataset, tmp_path / "b", steps=1, init_from=str(a.checkpoint),
                           **{**kw, "processor_steps": 2}), progress=False)
    assert b.step == 1 and len(calls) == 1
    copied = [k for k in seen if k in saved and saved[k].shape == seen[k].shape]
    assert any(k.startswith("blocks.0.") for k in copied) and any(k.startswith("in_norm.") for k in copied)
    for k in copied:
        assert torch.equal(seen[k], saved[k]), k
    assert any(k.startswith("blocks.1.") and k not in saved for k in seen)
    assert seen_counts == [(len(copied), len(seen) - len(copied))]  # (copied, left fresh)
    assert float(checkpoints.load(b.checkpoint)["optimizer"]["state"][0]["step"]) == 1
    with pytest.raises(ConfigError, match="holds a 'full' model, this run trains 'gns'"):
        train(small_config(tiny_dataset, tmp_path / "c", steps=1, init_from=str(a.checkpoint), model="gns",
                           **kw), progress=False)
    with pytest.raises(ConfigError, match="shares no tensor"):
        warm_start(torch.nn.Linear(2, 2), a.checkpoint, "full")
    torch.save({"step": 2}, tmp_path / "no-weights.pt")
    with pytest.raises(DataError, match="no-weights.pt is not a fluidmanip checkpoint"):
        warm_start(torch.nn.Linear(2, 2), tmp_path / "no-weights.pt", "full")
    assert not (tmp_path / "c").exists()
