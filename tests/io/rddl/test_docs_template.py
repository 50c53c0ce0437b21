"""The minimal RDDL POMDP of docs/rddl.md reads, checks and runs."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from rospomdp.io.rddl import read_rddl
from rospomdp.model import interpreter as it
from rospomdp.model.check import check_model

DOC = Path(__file__).resolve().parents[3] / "docs" / "rddl.md"


def _template() -> tuple[str, str]:
    section = DOC.read_text().split("## A minimal POMDP to start from", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```rddl\n(.*?)```", section, re.S)
    assert len(blocks) == 2, "the template section holds a domain and an instance block"
    return blocks[0], blocks[1]


def test_docs_template_reads_checks_and_runs(tmp_path: Path):
    domain, instance = _template()
    folder = tmp_path / "tiger"
    folder.mkdir()
    (folder / "domain.rddl").write_text(domain)
    (folder / "instance.rddl").write_text(instance)
    model = read_rddl(folder)
    check_model(model)
    g = model.grounding
    assert [a.name for a in g.actions] == ["listen", "open-left", "open-right", "noop"]
    worlds = it.initial_worlds(model)
    assert sorted(p for p, _ in worlds) == [0.5, 0.5]
    rng = np.random.default_rng(3)
    listen, open_left, open_right = g.actions[0], g.actions[1], g.actions[2]
    heard = {True: 0, False: 0}
    for _ in range(400):
        state = it.sample_initial_state(model, rng)
        left = bool(state[("tiger-left", ())])
        state, obs, reward, done = it.step(model, state, listen, rng)
        assert reward == -1.0 and not done
        heard[obs[0] == left] += 1
        door = open_right if left else open_left
        state, obs, reward, done = it.step(model, state, door, rng)
        assert reward == 10.0 and done
    assert 0.78 < heard[True] / 400 < 0.92  # hears the tiger's side 85 % of the time
