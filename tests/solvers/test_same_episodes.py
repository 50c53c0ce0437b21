"""The same seed gives the same POMCP episode as the recorded one (``episode_record.py``):
kernel refactors must not change a single decision, observation or reward."""

from __future__ import annotations

import json

import pytest

from tests.solvers import episode_record as R

RECORDED = json.loads(R.DATA.read_text())


@pytest.mark.parametrize("name", [c[0] for c in R.CASES])
def test_episode_matches_the_recording(name):
    assert R.record_case(name) == RECORDED[name]
