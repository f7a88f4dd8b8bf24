"""Files written before a solver field existed still count as generated with today's settings when the new field
sits at its default, which keeps the solver as it was; a changed value still refuses the file."""

import json
from dataclasses import replace

import pytest

from fluidmanip.data import generate as G
from fluidmanip.errors import DataError
from fluidmanip.groundtruth.params import PBFParams
from fluidmanip.typed_config import to_dict


def _meta(params: PBFParams) -> dict:
    return {"generator": {"scene": "rotation", "seed": 1}, "solver": json.loads(json.dumps(to_dict(params)))}


class _File:
    def __init__(self, meta):
        self.meta = meta

    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


def _check(monkeypatch, stored: dict, current: PBFParams) -> None:
    monkeypatch.setattr(G.episode_format, "EpisodeFile", lambda path: _File(stored))
    G._same_settings("old.h5", _meta(current))


def test_a_field_added_since_at_its_default_matches(monkeypatch):
    old = _meta(PBFParams())
    del old["solver"]["edge_rays"]  # as written before the field existed
    _check(monkeypatch, old, PBFParams())
    with pytest.raises(DataError, match="other settings"):
        _check(monkeypatch, old, replace(PBFParams(), edge_rays=32))


def test_a_changed_field_refuses_the_file(monkeypatch):
    with pytest.raises(DataError, match="other settings"):
        _check(monkeypatch, _meta(PBFParams()), replace(PBFParams(), substeps=8))
    with pytest.raises(DataError, match="other settings"):
        _check(monkeypatch, {**_meta(PBFParams()), "generator": {"scene": "rotation", "seed": 2}}, PBFParams())
