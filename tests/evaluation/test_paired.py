"""Paired per-episode differences and their bootstrap intervals (fluidmanip.reports.paired)."""

import numpy as np
import pytest

from fluidmanip.reports import paired


def test_interval_of_constant_differences_is_that_constant():
    mean, low, high = paired.bootstrap_mean([np.full(6, -2.5)], resamples=500)
    assert mean == low == high == pytest.approx(-2.5)


def test_pooled_resampling_keeps_each_sets_episode_count():
    # Within each set the difference is constant; only a resample that mixed the sets' counts would move the mean.
    mean, low, high = paired.bootstrap_mean([np.zeros(1), np.full(3, 10.0)], resamples=500)
    assert mean == low == high == pytest.approx(7.5)


def test_interval_covers_the_true_mean_about_as_often_as_stated():
    rng = np.random.default_rng(3)
    hits = 0
    trials = 200
    for i in range(trials):
        _, low, high = paired.bootstrap_mean([rng.normal(1.0, 2.0, 30)], resamples=1000, seed=i)
        hits += low <= 1.0 <= high
    assert 0.88 <= hits / trials <= 0.99  # percentile bootstrap at n = 30 under-covers a little


def test_per_frame_intervals_of_curves():
    curves = np.stack([np.linspace(0, 1, 5) + k for k in range(4)])  # [episodes, T]
    mean, low, high = paired.bootstrap_mean([curves], resamples=300)
    assert mean.shape == low.shape == high.shape == (5,)
    assert np.all(low <= mean) and np.all(mean <= high)
    assert np.allclose(high - low, (high - low)[0])  # the episodes differ by a constant at every frame


def _summary(a_eps, b_eps, a_leaks=None, b_crossed=None):
    rows = {}
    for model, eps in (("full", a_eps), ("gns", b_eps)):
        rows[model] = {name: {"chamfer_mm_episodes": list(v), "leak_episodes": [0.0] * len(v)} for name, v in eps.items()}
    if a_leaks:
        for name, v in a_leaks.items():
            rows["full"][name]["leak_episodes"] = list(v)
    for name, v in (b_crossed or {}).items():
        rows["gns"][name]["crossed_episodes"] = list(v)
    return rows


def test_rows_verdicts_and_pooled_groups():
    a = {"S": [1.0, 2.0, 3.0, 4.0], "U": [5.0, 5.0, 9.0], "V": [1.0, 1.0]}
    b = {"S": [3.0, 4.1, 5.0, 6.2], "U": [5.0, 4.0, 9.5], "V": [0.0, 0.5]}
    summary = _summary(a, b, a_leaks={"S": [0.02, 0.0, 0.0, 0.0]}, b_crossed={"S": [0.1, 0.3, 0.0, 0.0], "U": [0.5] * 3})
    rows = paired.paired_rows(summary, "full", "gns", ["S", "U", "V", "missing"], {"unseen": ["U", "V"], "one": ["S"]})
    by = {r["set"]: r for r in rows}
    assert list(by) == ["S", "U", "V", "unseen"]  # a one-set group repeats its set's row and is left out
    assert by["S"]["diff_mm"] == pytest.approx(-2.075) and by["S"]["a_closer"] == 4 and by["S"]["a_leak"] == pytest.approx(0.005)
    assert paired.verdict(by["S"], "full", "gns") == "full closer"
    assert paired.verdict(by["V"], "full", "gns") == "gns closer"
    assert paired.verdict(by["U"], "full", "gns") == "not resolved"
    assert by["unseen"]["pooled"] and by["unseen"]["episodes"] == 5
    assert by["unseen"]["diff_mm"] == pytest.approx(np.mean([0, 1, -0.5, 1, 0.5]))
    table = paired.paired_table(rows, "full", "gns")
    assert by["S"]["b_crossed"] == pytest.approx(0.1) and np.isnan(by["S"]["a_crossed"])
    # V predates the measure: the pool averages the episodes that have it
    assert by["unseen"]["b_crossed"] == pytest.approx(0.5)
    assert "| S | 4 | 2.5 | 4.6 | -2.1 | [" in table and "| 4 of 4 | 0.5 % / 0.0 % | nan % / 10.0 % | full closer |" in table
    assert "| **unseen** (pooled) | 5 |" in table


def test_sets_with_unequal_episode_counts_are_not_paired():
    rows = paired.paired_rows(_summary({"S": [1.0, 2.0]}, {"S": [1.0, 2.0, 3.0]}), "full", "gns", ["S"])
    assert rows == []


def test_divergence_finds_the_episode_and_frame_where_the_models_differ_most():
    ca = np.ones((3, 20))
    cb = np.ones((3, 20))
    cb[1, 12] = 9.0  # episode 1 differs most, at frame 12
    cb[2, 3] = 50.0  # before the first predicted frame: ignored
    summary = {"full": {"S": {"curves_episodes": ca.tolist()}}, "gns": {"S": {"curves_episodes": cb.tolist()}}}
    assert paired.divergence(summary, "full", "gns", "S", first=6) == (1, 12)
    assert paired.divergence(summary, "full", "mgn", "S", first=6) is None
    assert paired.snapshot_frames(12, 5, 19) == [5, 8, 12, 15, 19]
    assert paired.snapshot_frames(5, 5, 19) == [5, 12, 19]
