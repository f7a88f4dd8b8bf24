"""Weight averaging (`fluidmanip average`): the mean of runs warm-started from one checkpoint, entry by entry,
with the normalizers copied; runs that do not share a start, model or graph are refused with one line."""

import pytest
import torch

from fluidmanip import checkpoint as checkpoints
from fluidmanip.cli import main
from fluidmanip.errors import DataError
from fluidmanip.training.average import _buffer_names, average_checkpoints
from fluidmanip.training.train import train
from learned_fixtures import small_config

KW = dict(latent=8, processor_steps=1, batch_size=1, stats_samples=2, checkpoint_every=1, valid_every=0, log_every=1)


@pytest.fixture(scope="module")
def runs(tiny_dataset, tmp_path_factory):
    """A base run and two seeds warm-started from it, plus an unrelated run (its own normalizers)."""
    root = tmp_path_factory.mktemp("average")
    base = train(small_config(tiny_dataset, root / "base", steps=2, **KW), progress=False).checkpoint
    seeds = [train(small_config(tiny_dataset, root / f"s{s}", steps=2, seed=s, init_from=str(base), **KW),
                   progress=False).checkpoint for s in (1, 2)]
    other = train(small_config(tiny_dataset, root / "other", steps=2, seed=5, stats_samples=3,
                               **{k: v for k, v in KW.items() if k != "stats_samples"}), progress=False).checkpoint
    return base, seeds, other


def test_average_is_the_entrywise_mean_and_keeps_the_normalizers(runs, tmp_path):
    base, (a, b), _ = runs
    ca, cb = checkpoints.load(a), checkpoints.load(b)
    out = tmp_path / "soup.pt"
    assert main(["average", f"{a},{b}", "--out", str(out)]) == 0
    soup = checkpoints.load(out)
    assert soup["averaged_from"] == [str(a), str(b)] and soup["average_weights"] == [0.5, 0.5]
    assert "optimizer" not in soup and soup["variant"] == ca["variant"]
    buffers = _buffer_names(ca["variant"], ca["model_args"])
    assert buffers and buffers < set(ca["model"])
    differs = 0
    for name, wa in ca["model"].items():
        wb = cb["model"][name]
        if name in buffers:
            assert torch.equal(soup["model"][name], wa), name  # normalizers: copied
            continue
        differs += not torch.equal(wa, wb)
        torch.testing.assert_close(soup["model"][name], (wa + wb) / 2, rtol=0, atol=1e-7)
    assert differs > 0  # the seeds did move apart, so the mean is a new point
    # Weighted: all the weight on one input gives that input back.
    one = average_checkpoints([a, b], [1.0, 0.0])
    for name, w in ca["model"].items():
        torch.testing.assert_close(one["model"][name], w, rtol=0, atol=1e-7)
    # The averaged file rolls out like any checkpoint.
    sim, _ = checkpoints.simulator_from_checkpoint(out)
    assert sim is not None


def test_average_refuses_runs_that_did_not_share_a_start(runs, tmp_path, capsys):
    base, (a, _), other = runs
    with pytest.raises(DataError, match="normalizer statistics .* differ"):
        average_checkpoints([a, other])
    with pytest.raises(DataError, match="at least two"):
        average_checkpoints([a])
    with pytest.raises(DataError, match="one weight per checkpoint"):
        average_checkpoints([a, base], [1.0])
    assert main(["average", f"{a},{other}", "--out", str(tmp_path / "bad.pt")]) != 0
    assert "differ" in capsys.readouterr().err
    assert not (tmp_path / "bad.pt").exists()
    assert main(["average", f"{a},{base}", "--weights", "x,1", "--out", str(tmp_path / "bad.pt")]) != 0
