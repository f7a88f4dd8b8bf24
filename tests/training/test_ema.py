"""The weights' moving average (`ema`): it never changes what is trained, a checkpoint hands it out as its model,
and a stopped run resumes it exactly."""

import pytest
import torch

from fluidmanip import checkpoint as checkpoints
from fluidmanip.errors import ConfigError
from fluidmanip.training.train import train, update_average
from fluidmanip.training.train_config import TrainConfig
from learned_fixtures import small_config

KW = dict(latent=8, processor_steps=1, steps=3, batch_size=1, stats_samples=2, checkpoint_every=1, valid_every=0,
          log_every=1)


def test_ema_must_lie_below_one():
    with pytest.raises(ValueError, match=r"ema must lie in \[0, 1\)"):
        TrainConfig(train=("x",), ema=1.0)
    with pytest.raises(ValueError, match=r"ema must lie in \[0, 1\)"):
        TrainConfig(train=("x",), ema=-0.1)


def test_update_average_moves_each_weight_by_one_minus_decay_and_copies_buffers():
    avg, cur = torch.nn.Linear(2, 1), torch.nn.Linear(2, 1)
    avg.register_buffer("scale", torch.zeros(1))
    cur.register_buffer("scale", torch.full((1,), 3.0))
    before = [p.detach().clone() for p in avg.parameters()]
    update_average(avg, cur, 0.75)
    for a, b, w in zip(avg.parameters(), before, cur.parameters()):
        assert torch.allclose(a, 0.75 * b + 0.25 * w.detach())
    assert float(avg.scale) == 3.0


def test_ema_leaves_training_alone_and_checkpoints_hand_out_the_average(tiny_dataset, tmp_path, one_thread):
    plain = checkpoints.load(train(small_config(tiny_dataset, tmp_path / "plain", **KW), progress=False).checkpoint)
    avg = checkpoints.load(train(small_config(tiny_dataset, tmp_path / "ema", ema=0.5, **KW), progress=False).checkpoint)
    assert "trained" not in plain
    for k in plain["model"]:  # the same optimizer steps, with or without the average
        assert torch.equal(plain["model"][k], avg["trained"][k]), k
    moved = [k for k in avg["model"] if not torch.equal(avg["model"][k], avg["trained"][k])]
    assert moved and all(not k.endswith(("mean", "std")) for k in moved)  # weights averaged, normalizers not
    # The rollout's network is the average.
    model = checkpoints.model_from_checkpoint(avg)
    for k, v in model.state_dict().items():
        assert torch.equal(v, avg["model"][k]), k


def test_a_stopped_ema_run_resumes_both_weight_sets_exactly(tiny_dataset, tmp_path, one_thread):
    whole = checkpoints.load(train(small_config(tiny_dataset, tmp_path / "a", ema=0.5, **KW), progress=False).checkpoint)
    cfg = small_config(tiny_dataset, tmp_path / "b", ema=0.5, **KW)
    train(cfg, progress=False, stop_after=1)
    part = checkpoints.load(train(cfg, resume=True, progress=False).checkpoint)
    for entry in ("model", "trained"):
        for k in whole[entry]:
            assert torch.equal(whole[entry][k], part[entry][k]), (entry, k)
    with pytest.raises(ConfigError, match="moving average cannot be switched"):
        train(small_config(tiny_dataset, tmp_path / "b", ema=0.9, **{**KW, "steps": 5}), resume=True, progress=False)
