"""One decision's search below the root (``solvers.tree_export``): consistent with the root
statistics the plan info reports, for POMCP and DESPOT; recorded in the log only behind
``--record-search``; drawn in the report as nested ``<details>``."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rospomdp.belief import ParticleBelief
from rospomdp.cli import main
from rospomdp.cli.common import EXIT_NOT_REACHED
from rospomdp.compile.rng import seed_stream
from rospomdp.execution.log import read_log
from rospomdp.report.render import search_tree
from rospomdp.solvers import DespotConfig, SolverConfig, make_planner
from tests.solvers import pomdp_toys as T

ARMADILLO = str(Path(__file__).resolve().parents[2] / "examples" / "armadillo")


def _pomcp_consistent(node: dict[str, Any], top_all: bool) -> int:
    """Check a POMCP node and everything under it; returns the branches seen."""
    seen = 1
    acts = node["actions"]
    assert [a["n"] for a in acts] == sorted((a["n"] for a in acts), reverse=True)
    if top_all:  # every backup through the node goes through one of its actions
        assert node["n"] == sum(a["n"] for a in acts)
    for a in acts:
        assert a["n"] > 0 and math.isfinite(a["q"])
        kids = a.get("obs", [])
        # an action's visits: its children's plus the simulations that stopped at it
        assert sum(o["n"] for o in kids) <= a["n"]
        for o in kids:
            assert o["n"] == o["node"]["n"] >= 1
            seen += _pomcp_consistent(o["node"], top_all)
    return seen


@pytest.mark.parametrize("threads", [1])
def test_pomcp_tree_matches_the_root_statistics(threads: int) -> None:
    m = T.findcan()
    cfg = SolverConfig(seed=3, sims_per_move=3000, time_per_move=None, threads=threads)
    p = make_planner("pomcp", m, cfg)
    b = ParticleBelief.from_initial(m, 400, seed_stream(3))
    a, info = p.plan(b)
    tree = p.search_tree(0, 3)
    assert tree["planner"] == "pomcp" and tree["workers"] == threads
    root = tree["root"]
    logged = {e["a"]: (e["n"], e["q"]) for e in info.to_dict(top=None)["root"]}
    assert {x["a"]: (x["n"], x["q"]) for x in root["actions"]} == logged
    assert root["actions"][0]["n"] == int(info.n.max())
    assert root["n"] == int(info.n.sum())
    assert _pomcp_consistent(root, top_all=True) > 10
    # three levels: action -> observation -> action -> observation -> action
    deep = [o2 for x in root["actions"] for o in x["obs"] for y in o["node"]["actions"]
            for o2 in y.get("obs", [])]  # fmt: skip
    assert deep and all("obs" not in z for o2 in deep for z in o2["node"]["actions"])
    # top 2: the two most visited of each node, the rest counted
    small = p.search_tree(2, 2)["root"]
    assert [x["a"] for x in small["actions"]] == [x["a"] for x in root["actions"][:2]]
    assert small["more_actions"] == len(root["actions"]) - 2
    assert all(len(x["obs"]) <= 2 for x in small["actions"])
    assert all("obs" not in y for x in small["actions"] for o in x["obs"]
               for y in o["node"]["actions"])  # fmt: skip
    # after the world's step the tree is re-rooted and searched again: still consistent
    obs, _r, _d = m.step(b.particles[0].copy(), a, np.empty(3, np.int64), seed_stream(9))
    if p.update(a, int(obs)):
        _a2, info2 = p.plan(b)
        root2 = p.search_tree(0, 2)["root"]
        assert root2["n"] == int(info2.n.sum())
        _pomcp_consistent(root2, top_all=True)


def _despot_consistent(node: dict[str, Any]) -> None:
    assert node["lower"] <= node["upper"] + 1e-9
    for a in node["actions"]:
        assert a["q"] == a["lower"] <= a["upper"] + 1e-9
        kids = a.get("obs", [])
        # scenarios that did not end at the action go to one child per observation
        assert sum(o["n"] for o in kids) <= node["n"]
        for o in kids:
            assert o["n"] == o["node"]["n"] >= 1
            _despot_consistent(o["node"])


def test_despot_tree_matches_the_root_bounds() -> None:
    m = T.findcan()
    k = 200
    cfg = SolverConfig(seed=11, sims_per_move=300, time_per_move=None,
                       despot=DespotConfig(scenarios=k))  # fmt: skip
    p = make_planner("despot", m, cfg)
    b = ParticleBelief.from_initial(m, 200, np.array([7], np.uint64))
    _a, info = p.plan(b)
    tree = p.search_tree(0, 3)
    assert tree["planner"] == "despot" and tree["scenarios"] == k
    root = tree["root"]
    assert root["n"] == k
    assert (root["lower"], root["upper"]) == p.root_bounds()
    got = {x["a"]: (x["n"], x["q"]) for x in root["actions"]}
    want = {a: (int(info.n[a]), float(info.q[a])) for a in range(m.n_actions)
            if not np.isnan(info.q[a])}  # fmt: skip
    assert got == want
    # trials: every trial goes through one root action
    assert sum(x["n"] for x in root["actions"]) == info.simulations
    _despot_consistent(root)
    assert any(o["node"]["actions"] for x in root["actions"] for o in x.get("obs", []))


def _run(tmp_path: Path, name: str, *extra: str) -> list[dict[str, Any]]:
    log = tmp_path / f"{name}.jsonl"
    args = ["run", ARMADILLO, "--sims", "400", "--max-steps", "4", "--seed", "2"]
    assert main([*args, "--log", str(log), *extra]) == EXIT_NOT_REACHED  # 4 steps: no goal
    records = read_log(log)
    recording = "--record-search" in extra
    assert ("record_search" in records[0]["config"]) == recording  # header as before if off
    return [r for r in records if r.get("type") == "step"]


@pytest.mark.parametrize("solver", ["pomcp", "despot"])
def test_the_log_records_the_search_only_with_the_flag(tmp_path: Path, solver: str) -> None:
    plain = _run(tmp_path, "plain", "--solver", solver)
    assert plain and all("search" not in s["planning"] for s in plain)
    rec = _run(tmp_path, "rec", "--solver", solver, "--record-search", "2", "--record-depth", "2")
    # the same decisions (recording reads the tree after the plan, it changes nothing)
    assert [s["action"] for s in rec] == [s["action"] for s in plain]
    for s in rec:
        tree = s["planning"]["search"]
        assert tree["planner"] == solver and tree["top"] == 2 and tree["depth"] == 2
        acts = tree["root"]["actions"]
        assert len(acts) <= 2 and acts
        if solver == "pomcp":  # the root's most visited actions, as the log's root list
            assert [(x["a"], x["n"], x["q"]) for x in acts] == [
                (e["a"], e["n"], e["q"]) for e in s["planning"]["root"][:2]
            ]
        names = [o.get("name") for x in acts for o in x.get("obs", [])]
        assert names and all(isinstance(n, str) for n in names)  # decoded observation symbols
    size = sum(len(json.dumps(s["planning"])) for s in rec)
    assert size > sum(len(json.dumps(s["planning"])) for s in plain)


def test_report_draws_the_tree_as_nested_details() -> None:
    tree = {
        "planner": "despot", "top": 2, "depth": 2, "workers": 1, "scenarios": 10,
        "root": {"n": 10, "lower": -3.0, "upper": 5.0, "more_actions": 1, "actions": [
            {"a": 0, "name": "sense", "n": 7, "q": -1.0, "lower": -1.0, "upper": 4.0, "rho": 0.0,
             "more_obs": 0, "obs": [
                {"o": 1, "name": "seen<&>", "n": 6, "node": {
                    "n": 6, "lower": 1.0, "upper": 2.0, "more_actions": 0,
                    "actions": [{"a": 4, "name": "pick", "n": 3, "q": 1.5, "lower": 1.5,
                                 "upper": 2.0, "rho": 1.0}]}}]},
            {"a": 4, "name": "pick", "n": 3, "q": -2.0, "lower": -2.0, "upper": 1.0, "rho": -1.0,
             "more_obs": 0, "obs": []}]},
    }  # fmt: skip
    html = search_tree(tree)
    assert html.count("<details class=branch>") == 2  # sense, and its observation
    assert "obs seen&lt;&amp;&gt;" in html and "1 more action(s)" in html
    assert "n=6 [1.00, 2.00]" in html and "n=3 Q=1.50 [1.50, 2.00]" in html
    assert len(re.findall(r"<ul class=tree>", html)) == 3
