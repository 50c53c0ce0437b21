"""The benchmark domains (benchmarks/domains/) behave as the standard definitions, checked on
pyRDDLGym's own simulator: rewards, termination, and chi-square tests (fixed seeds) of every
random part (check accuracy, the Tag opponent, the initial-state samplers)."""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pyRDDLGym
import pytest
from scipy import stats

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCH))

from quality_lib import domains as D  # noqa: E402

# pyRDDLGym's action-bound analysis notes that "exactly one action" is not a box constraint
pytestmark = pytest.mark.filterwarnings("ignore:Action precondition")

P_MIN = 1e-3  # chi-square p-value floor; seeds are fixed, so a pass is reproducible


def make_env(tmp: Path, domain: str, instance: str, seed: int = 0):
    tmp.mkdir(parents=True, exist_ok=True)
    (tmp / "domain.rddl").write_text(domain)
    (tmp / "instance.rddl").write_text(instance)
    env = pyRDDLGym.make(str(tmp / "domain.rddl"), str(tmp / "instance.rddl"))
    env.reset(seed=seed)
    return env


def rs_env(tmp: Path, spec=D.ROCKSAMPLE_7_8, good=None, start=None, horizon=D.HORIZON, seed=0):
    return make_env(
        tmp,
        D.rocksample_domain(),
        D.rocksample_instance(spec, good=good, start=start, horizon=horizon),
        seed,
    )


def chisquare_p(counts: Counter, probs: dict) -> float:
    keys = sorted(k for k, p in probs.items() if p > 0)
    counts = Counter({k: v for k, v in counts.items() if v})
    assert set(counts) <= set(keys), f"outcomes {set(counts) - set(keys)} have probability 0"
    n = sum(counts.values())
    obs = np.array([counts.get(k, 0) for k in keys], dtype=float)
    exp = np.array([probs[k] * n for k in keys])
    if len(keys) == 1:
        return 1.0
    return float(stats.chisquare(obs, exp).pvalue)


# ---- committed files ------------------------------------------------------------------------


def test_committed_files_are_generated_and_parse(tmp_path: Path) -> None:
    D.write_committed(tmp_path)
    for name, folder in D.committed_models().items():
        for rel in ("domain.rddl", "instance.rddl"):
            assert (folder / rel).read_text() == (tmp_path / name / rel).read_text(), (
                f"{folder / rel} is stale: run benchmarks/quality_lib/domains.py"
            )
        env = pyRDDLGym.make(str(folder / "domain.rddl"), str(folder / "instance.rddl"))
        env.reset(seed=0)


def test_layouts_match_the_published_ones() -> None:
    assert D.ROCKSAMPLE_7_8.start == (0, 3) and D.ROCKSAMPLE_7_8.k == 8
    assert D.ROCKSAMPLE_7_8.rocks[3] == (6, 3) and D.ROCKSAMPLE_7_8.rocks[7] == (1, 6)
    assert D.ROCKSAMPLE_11_11.start == (0, 5) and D.ROCKSAMPLE_11_11.k == 11
    assert D.ROCKSAMPLE_11_11.rocks[-1] == (9, 9)
    assert len(D.TAG_CELLS) == 29 and len(set(D.TAG_CELLS)) == 29
    assert all(y <= 1 or 5 <= x <= 7 for x, y in D.TAG_CELLS)


# ---- RockSample -----------------------------------------------------------------------------


def test_rocksample_moves_and_edges(tmp_path: Path) -> None:
    n = D.ROCKSAMPLE_7_8.n
    env = rs_env(tmp_path / "a", start=(3, 3))
    for act, (x, y) in (("north", (3, 4)), ("east", (4, 4)), ("south", (4, 3)), ("west", (3, 3))):
        _, r, term, _, _ = env.step({act: True})
        assert (env.state["x"], env.state["y"]) == (x, y) and r == 0 and not term
    for start, act in (((2, n - 1), "north"), ((2, 0), "south"), ((0, 2), "west")):
        env = rs_env(tmp_path / act, start=start)
        _, r, term, _, _ = env.step({act: True})
        assert (env.state["x"], env.state["y"]) == start, f"{act} off the edge must stay"
        assert r == -100 and not term


def test_rocksample_east_edge_exits_with_10(tmp_path: Path) -> None:
    n = D.ROCKSAMPLE_7_8.n
    env = rs_env(tmp_path, start=(n - 1, 2))
    _, r, term, _, _ = env.step({"east": True})
    assert r == 10 and term and env.state["exited"]


def test_rocksample_sample(tmp_path: Path) -> None:
    spec = D.ROCKSAMPLE_7_8
    good = [i == 3 for i in range(spec.k)]  # only r3 at (6, 3) is good
    env = rs_env(tmp_path / "good", good=good, start=spec.rocks[3])
    _, r, term, _, _ = env.step({"sample": True})
    assert r == 10 and not term and not env.state["good___r3"]
    _, r, _, _, _ = env.step({"sample": True})
    assert r == -10, "a sampled rock is bad"
    env = rs_env(tmp_path / "bad", good=good, start=spec.rocks[0])
    _, r, _, _, _ = env.step({"sample": True})
    assert r == -10 and env.state["good___r3"]
    env = rs_env(tmp_path / "none", good=good, start=(1, 1))
    assert (1, 1) not in spec.rocks
    _, r, _, _, _ = env.step({"sample": True})
    assert r == -100


@pytest.mark.parametrize(
    ("start", "rock", "is_good"), [((0, 3), 3, True), ((0, 3), 6, False), ((6, 3), 3, True)]
)
def test_rocksample_check_accuracy(tmp_path: Path, start, rock: int, is_good: bool) -> None:
    """P(reading_good) = acc if the rock is good, 1 - acc if bad, acc = (1 + 2^(-d/20)) / 2."""
    spec = D.ROCKSAMPLE_7_8
    good = [i == rock and is_good for i in range(spec.k)]
    env = rs_env(tmp_path, good=good, start=start, horizon=100_000, seed=11 + rock)
    draws = 300 if start == spec.rocks[rock] else 2000  # d = 0: every reading is right
    hits = 0
    for _ in range(draws):
        obs, r, term, _, _ = env.step({f"check___r{rock}": True})
        assert r == 0 and not term
        hits += bool(obs["reading_good"])
    acc = spec.check_accuracy(rock, start)
    p_good = acc if is_good else 1.0 - acc
    p = chisquare_p(Counter({True: hits, False: draws - hits}), {True: p_good, False: 1 - p_good})
    assert p > P_MIN, f"reading_good in {hits}/{draws}, expected p {p_good:.4f}"
    # and the model's distance formula is the standard one
    d = np.hypot(start[0] - spec.rocks[rock][0], start[1] - spec.rocks[rock][1])
    assert acc == pytest.approx((1 + 2 ** (-d / 20)) / 2)


def test_rocksample_no_reading_without_check(tmp_path: Path) -> None:
    env = rs_env(tmp_path, good=[True] * 8, start=(2, 2))
    for act in ("north", "south", "sample", "east", "west"):
        obs, _, _, _, _ = env.step({act: True})
        assert not obs["reading_good"]


def test_rocksample_random_episodes(tmp_path: Path) -> None:
    """Random policies: rewards only take the specified values, the state stays on the grid
    (pyRDDLGym checks the state invariants) and an episode ends only by exiting east."""
    spec = D.ROCKSAMPLE_7_8
    env = rs_env(tmp_path, good=[i % 2 == 0 for i in range(spec.k)], seed=3)
    rng = np.random.default_rng(3)
    acts = ["north", "south", "east", "west", "sample"] + [f"check___r{i}" for i in range(8)]
    weights = np.full(len(acts), 0.7 / (len(acts) - 1))
    weights[2] = 0.3  # east more often, so that episodes do end
    ends = 0
    for _ in range(15):
        env.reset()
        for _ in range(D.HORIZON):
            x = env.state["x"]
            a = acts[rng.choice(len(acts), p=weights)]
            _, r, term, trunc, _ = env.step({a: True})
            assert r in (0, 10, -10, -100)
            if term:
                assert a == "east" and x == spec.n - 1 and r == 10
                ends += 1
            if term or trunc:
                break
    assert ends > 0


def test_rocksample_initial_belief_as_read() -> None:
    """rospomdp's reader sees the prior of the pragmas: the start cell and k fair coins; the
    int ranges; the five moves and k checks, all always legal, and no no-op."""
    from rospomdp.io.rddl import read_rddl

    for spec, name in (
        (D.ROCKSAMPLE_7_8, "rocksample_7_8"),
        (D.ROCKSAMPLE_11_11, "rocksample_11_11"),
    ):
        m = read_rddl(D.committed_models()[name])
        facts = {(a.fluent, a.args): a.value for a in m.initial.facts}
        assert facts == {("x", ()): spec.start[0], ("y", ()): spec.start[1]}
        assert not m.initial.choices
        assert sorted((b.fluent, b.args, b.p) for b in m.initial.bernoulli) == sorted(
            ("good", (f"r{i}",), 0.5) for i in range(spec.k)
        )
        assert m.fluents["x"].bounds == (0, spec.n - 1) == m.fluents["y"].bounds
        names = [a.name for a in m.grounding.actions]
        assert names == ["north", "south", "east", "west", "sample"] + [
            f"check(r{i})" for i in range(spec.k)
        ]
        assert all(
            str(a.precondition) == str(m.actions["north"].precondition) for a in m.actions.values()
        )


def test_rocksample_15_15_layouts(tmp_path: Path) -> None:
    a, b, a2 = D.rocksample_15_15(1), D.rocksample_15_15(2), D.rocksample_15_15(1)
    assert a == a2 and a != b
    for spec in (a, b):
        assert spec.n == 15 and spec.k == 15 and spec.start == (0, 7)
        assert len(set(spec.rocks)) == 15
        assert all(0 <= x < 15 and 0 <= y < 15 for x, y in spec.rocks)
    folder = D.write_rocksample(a, tmp_path / "rs15")
    env = pyRDDLGym.make(str(folder / "domain.rddl"), str(folder / "instance.rddl"))
    env.reset(seed=0)
    assert len([k for k in env.state if k.startswith("good___")]) == 15


# ---- Tag ------------------------------------------------------------------------------------


def tag_env(tmp: Path, robot, opponent, horizon=D.HORIZON, seed=0):
    return make_env(tmp, D.tag_domain(), D.tag_instance(robot, opponent, horizon), seed)


def test_tag_opponent_rule_examples() -> None:
    """Hand-worked cases of the rule (Pineau et al. 2003; DESPOT's base_tag.cpp)."""
    assert D.tag_opponent_distribution((0, 0), (9, 1)) == pytest.approx({(9, 1): 1.0})
    assert D.tag_opponent_distribution((6, 3), (6, 4)) == pytest.approx(
        {(7, 4): 0.2, (5, 4): 0.2, (6, 4): 0.6}
    )
    assert D.tag_opponent_distribution((2, 0), (4, 0)) == pytest.approx(
        {(5, 0): 0.4, (4, 1): 0.2, (4, 0): 0.4}
    )
    assert D.tag_opponent_distribution((3, 1), (3, 1)) == pytest.approx(
        {(4, 1): 0.2, (2, 1): 0.2, (3, 0): 0.2, (3, 1): 0.4}
    )
    for r in D.TAG_CELLS[::4]:
        for o in D.TAG_CELLS[::3]:
            dist = D.tag_opponent_distribution(r, o)
            assert sum(dist.values()) == pytest.approx(1.0)
            for c in dist:
                assert D.tag_inside(c)
                assert abs(c[0] - r[0]) >= abs(o[0] - r[0]) or o[0] == r[0]
                assert abs(c[1] - r[1]) >= abs(o[1] - r[1]) or o[1] == r[1]


@pytest.mark.parametrize(
    ("robot", "opponent", "action"),
    [
        ((2, 0), (4, 0), "east"),
        ((6, 3), (6, 4), "north"),
        ((3, 1), (3, 1), "west"),
        ((9, 0), (5, 3), "south"),
        ((0, 1), (9, 1), "tag"),
    ],
)
def test_tag_opponent_moves_by_the_rule(tmp_path: Path, robot, opponent, action) -> None:
    """The opponent's next cell, chi-square against the rule; it reacts to the robot's cell
    before the robot's own (simultaneous) move."""
    env = tag_env(tmp_path, robot, opponent, seed=sum(robot) * 7 + sum(opponent))
    counts: Counter = Counter()
    for _ in range(1500):
        env.reset()
        env.step({action: True})
        counts[(int(env.state["ox"]), int(env.state["oy"]))] += 1
    expected = D.tag_opponent_distribution(robot, opponent)
    assert chisquare_p(counts, expected) > P_MIN, (counts, expected)


def test_tag_robot_moves_rewards_and_observations(tmp_path: Path) -> None:
    env = tag_env(tmp_path / "a", (6, 2), (0, 0))
    for act, cell in (
        ("north", (6, 3)),
        ("east", (7, 3)),
        ("east", (7, 3)),
        ("south", (7, 2)),
        ("south", (7, 1)),
        ("south", (7, 0)),
        ("south", (7, 0)),
        ("west", (6, 0)),
    ):
        obs, r, term, _, _ = env.step({act: True})
        assert (env.state["rx"], env.state["ry"]) == cell, act
        assert (obs["seen_x"], obs["seen_y"]) == cell and r == -1 and not term
        same = cell == (env.state["ox"], env.state["oy"])
        assert bool(obs["seen_opponent"]) == same
    env = tag_env(tmp_path / "b", (3, 0), (5, 1))
    obs, r, term, _, _ = env.step({"tag": True})
    assert r == -10 and not term and (obs["seen_x"], obs["seen_y"]) == (3, 0)
    env = tag_env(tmp_path / "c", (5, 1), (5, 1))
    _, r, term, _, _ = env.step({"tag": True})
    assert r == 10 and term


def test_tag_sees_opponent_in_its_cell(tmp_path: Path) -> None:
    """Robot walks into the opponent's cell: seen_opponent is true exactly when they share it."""
    env = tag_env(tmp_path, (0, 0), (9, 1), seed=4)  # the opponent is stuck in its corner
    seen = []
    for _ in range(9):
        obs, _, _, _, _ = env.step({"east": True})
        seen.append(bool(obs["seen_opponent"]))
    obs, _, _, _, _ = env.step({"north": True})
    assert (obs["seen_x"], obs["seen_y"]) == (9, 1)
    assert obs["seen_opponent"] and not any(seen)


def test_tag_initial_belief_as_read() -> None:
    """rospomdp's reader sees two independent uniform choices over the 29 cells (robot,
    opponent), the int ranges of states and observations, and the five actions."""
    from rospomdp.io.rddl import read_rddl

    m = read_rddl(D.committed_models()["tag"])
    assert not m.initial.facts and not m.initial.bernoulli
    assert len(m.initial.choices) == 2
    for choice, (fx, fy) in zip(m.initial.choices, (("rx", "ry"), ("ox", "oy")), strict=True):
        cells = []
        for opt in choice.options:
            assert opt.weight == pytest.approx(1 / 29)
            vals = {a.fluent: a.value for a in opt.assignments}
            cells.append((vals[fx], vals[fy]))
        assert sorted(cells) == sorted(D.TAG_CELLS)
    for f, hi in (("rx", 9), ("ox", 9), ("seen_x", 9), ("ry", 4), ("oy", 4), ("seen_y", 4)):
        assert m.fluents[f].bounds == (0, hi)
    assert [a.name for a in m.grounding.actions] == ["north", "south", "east", "west", "tag"]


# ---- RockSample, legal variant ---------------------------------------------------------------


def test_rocksample_legal_variant_has_the_same_dynamics(tmp_path: Path) -> None:
    """On pyRDDLGym (which does not enforce preconditions) the legal variant gives the same
    states, rewards and observations as the standard domain for the same seed and actions."""
    spec = D.ROCKSAMPLE_7_8
    good = [i % 3 == 0 for i in range(spec.k)]
    envs = []
    for legal in (False, True):
        envs.append(
            make_env(
                tmp_path / str(legal),
                D.rocksample_domain(legal),
                D.rocksample_instance(spec, good=good, legal=legal, horizon=1000),
                seed=21,
            )
        )
    rng = np.random.default_rng(21)
    acts = ["north", "south", "east", "west", "sample"] + [f"check___r{i}" for i in range(8)]
    for _ in range(300):
        a = acts[rng.integers(len(acts))]
        outs = [e.step({a: True}) for e in envs]
        (o1, r1, t1, _, _), (o2, r2, t2, _, _) = outs
        assert (o1, r1, t1) == (o2, r2, t2) and envs[0].state == envs[1].state
        if t1:
            for e in envs:
                e.reset()


def test_rocksample_legal_variant_as_read(tmp_path: Path) -> None:
    """rospomdp reads the -100 actions as invalid actions with penalty -100, and they are
    exactly the standard domain's -100 cases."""
    from rospomdp.io.rddl import read_rddl
    from rospomdp.model import interpreter as it

    spec = D.ROCKSAMPLE_7_8
    folder = D.write_rocksample(spec, tmp_path / "legal", legal=True)
    m = read_rddl(folder)
    assert m.invalid_penalty == -100
    for x, y in ((0, 0), (6, 6), (2, 0), (3, 3), (0, 1)):
        state = it.default_state(m)
        state[("x", ())], state[("y", ())] = x, y
        for ga in m.grounding.actions:
            name = ga.name
            ok = it.is_legal(m, state, ga)
            expect = not (
                (name == "north" and y == spec.n - 1)
                or (name == "south" and y == 0)
                or (name == "west" and x == 0)
                or (name == "sample" and (x, y) not in spec.rocks)
            )
            assert ok == expect, (name, x, y)
