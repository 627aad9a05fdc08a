"""A closed target part stays put under gravity (no contact, no actuation)."""

from __future__ import annotations

import pytest

from assets.helpers import drift_ok, settle_drift
from hiddenkin.assets.splits import SPLIT_SIZES, load_split


def _sample():
    out = []
    for name in SPLIT_SIZES:
        out += load_split(name, limit=4)
    return out


@pytest.mark.parametrize("obj", _sample(), ids=lambda o: o.name)
def test_sample_is_stable(obj) -> None:
    drift = settle_drift(obj)
    assert drift_ok(obj, drift), f"{obj.name} drifted {drift}"


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SPLIT_SIZES))
def test_all_splits_stable(name: str) -> None:
    bad = []
    for obj in load_split(name):
        drift = settle_drift(obj)
        if not drift_ok(obj, drift):
            bad.append((obj.name, drift))
    assert not bad, bad
