"""The validation scenes run and measure what they claim (small sizes; the full figures are benchmarks)."""

import math

import numpy as np
import pytest

from fluidmanip.groundtruth import validation as V
from fluidmanip.groundtruth.params import PBFParams


def test_orifice_measures_a_draining_jet():
    r = V.orifice(PBFParams(), hole=4, tank=12, depth=8, window=(0.08, 0.2))
    assert 0.2 < r["Cd"] < 1.0 and 0.5 < r["Cv"] < 1.1
    # The head is the liquid's height: ~8 spacings at the start, falling while it drains.
    assert 0.02 < r["head_m"] < 8 * 0.006
    assert r["Q_m3_s"] == pytest.approx(r["Cd"] * (4 * 0.006) ** 2 * math.sqrt(2 * 9.81 * r["head_m"]))


def test_floor_film_spreads_and_coulomb_stops_it():
    slip = V.floor_film(PBFParams(), side=5, seconds=1.0)
    held = V.floor_film(PBFParams(coulomb=0.6), side=5, seconds=1.0)
    cube = np.sqrt(2.0) * 2 * 0.006 / np.sqrt(3.0)  # RMS radius of the 5 x 5 footprint, roughly
    assert slip["radius_end"] > 3 * cube and slip["monolayer"] > 0.9
    assert held["radius_end"] < 0.25 * slip["radius_end"] and held["frozen"] > 0.5 > slip["frozen"]


def test_rest_reports_density_and_jitter():
    r = V.rest(PBFParams(), particles=600, frames=10)
    assert 0.98 < r["density_mean"] < 1.03 and r["density_p99"] > r["density_mean"]
    assert 0.0 < r["jitter"] < 1.0
