"""The validation scenes run and measure what they claim (small sizes; the full figures are benchmarks)."""

import math

import numpy as np
import pytest

from fluidmanip.groundtruth import validation as validation_checks
from fluidmanip.groundtruth.params import PBFParams


@pytest.mark.slow
def test_orifice_measures_a_draining_jet():
    r = validation_checks.orifice(PBFParams(), hole=4, tank=12, depth=8, window=(0.08, 0.2))
    assert 0.2 < r["Cd"] < 1.0 and 0.5 < r["Cv"] < 1.1
    # The head is the liquid's height: ~8 spacings at the start, falling while it drains.
    assert 0.02 < r["head_m"] < 8 * 0.006
    assert r["Q_m3_s"] == pytest.approx(r["Cd"] * (4 * 0.006) ** 2 * math.sqrt(2 * 9.81 * r["head_m"]))
    # The jet's mean speed is a weighted mean of its core's and its outer part's.
    assert min(r["Cv_core"], r["Cv_outer"]) <= r["Cv"] <= max(r["Cv_core"], r["Cv_outer"])


@pytest.mark.slow
def test_floor_film_stops_as_a_puddle_only_with_contact_line_pinning():
    """Without film friction a monolayer has no pressure left and slides apart; the default film Coulomb
    term stops it once it is one particle thick."""
    pinned = validation_checks.floor_film(PBFParams(), side=5, seconds=1.0)
    slips = validation_checks.floor_film(PBFParams(film_coulomb=0.0), side=5, seconds=1.0)
    assert pinned["monolayer"] > 0.9 and slips["monolayer"] > 0.9
    assert pinned["radius_end"] < 0.25 * slips["radius_end"] and pinned["frozen"] > 0.5 > slips["frozen"]
    # It did spread: the 5 x 5 footprint's RMS radius is 1.4 spacings.
    assert pinned["radius_end"] > 2.0 * 1.4 * 0.006


@pytest.mark.slow
def test_rest_reports_density_and_jitter():
    r = validation_checks.rest(PBFParams(), particles=1200, frames=10)  # five layers: a bulk between walls and top
    assert 0.98 < r["density_mean"] < 1.03 and r["density_p99"] > r["density_mean"]
    assert 0.0 < r["jitter"] < 1.0
    parts = [r["jitter_walls"], r["jitter_surface"], r["jitter_bulk"]]
    assert all(0.0 < v < 2.0 for v in parts)  # every region holds particles
    # RMS over the regions brackets the mean of the per-frame RMS values
    assert min(parts) <= 1.05 * r["jitter"] and max(parts) >= 0.95 * r["jitter"]


def test_the_rest_bulk_is_counted_for_the_kernel_radius_in_use():
    """The bulk's neighbour threshold follows the kernel: 7/8 of a lattice site's 32 neighbours at 2 spacings, of 18
    at 1.5, so a narrower kernel still has a bulk to measure."""
    assert [validation_checks.lattice_neighbours(r) for r in (1.5, 2.0, 2.5)] == [18, 32, 80]
    r = validation_checks.rest(PBFParams(kernel_radius=1.5), particles=1200, frames=4)
    assert math.isfinite(r["density_mean"]) and math.isfinite(r["density_p99"])
