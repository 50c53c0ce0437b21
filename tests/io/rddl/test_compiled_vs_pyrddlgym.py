"""The compiled simulator against pyRDDLGym's own on every IPPC POMDP domain (issue 4 item 3):
same state, same action, the same distributions of next state, observation, reward, done."""

from __future__ import annotations

import numpy as np
import pytest

from rospomdp.io.rddl import read_rddl
from rospomdp.io.rddl.corpus import ippc_pomdp, problem
from rospomdp.io.rddl.pyrddl import PyRDDLSim
from rospomdp.model import interpreter as it
from tests.io.rddl.helpers import same_distribution


def compiled_vs_pyrddlgym(path, instance, n: int, n_actions: int, seed: int) -> list[str]:  # type: ignore[no-untyped-def]
    from rospomdp.compile import compile_model
    from rospomdp.compile.rng import seed_stream

    m = read_rddl(path, instance)
    c = compile_model(m)
    ref = PyRDDLSim(path, instance, seed=seed)
    rng = np.random.default_rng(seed)
    stream = seed_stream(seed, 1)
    s = it.sample_initial_state(m, rng)
    for _ in range(3):  # a few random steps away from the initial state
        legal = [a for a in m.grounding.actions if it.is_legal(m, s, a)]
        s, *_ = it.step(m, s, legal[rng.integers(len(legal))], rng)
    arr = c.state_from_dict(s)
    out = c.new_state()
    legal = [a for a in m.grounding.actions if it.is_legal(m, s, a)]
    bad: list[str] = []
    for a in [legal[i] for i in rng.choice(len(legal), min(n_actions, len(legal)), replace=False)]:
        ours, theirs = [], []
        for _ in range(n):
            obs, r, done = c.step(arr, a.index, out, stream)
            ours.append((out.copy(), int(obs), round(float(r), 9), bool(done)))
            nxt, o, r2, d2 = ref.step(m, s, a)
            theirs.append((c.state_from_dict(nxt), c.obs_from_tuple(a.index, o), round(r2, 9), d2))
        tests = [
            (
                f"next {m.grounding.key_name(m, k)}",
                [x[0][i] for x in ours],
                [x[0][i] for x in theirs],
            )
            for i, k in enumerate(m.grounding.state.keys)
        ]
        tests += [
            ("obs id", [x[1] for x in ours], [x[1] for x in theirs]),
            ("reward", [x[2] for x in ours], [x[2] for x in theirs]),
            ("done", [x[3] for x in ours], [x[3] for x in theirs]),
        ]
        for name, xa, xb in tests:
            p = same_distribution(xa, xb, 1e-3)
            if p < 1e-3 / len(tests):
                bad.append(f"{a.name} {name}: p={p:.2g}")
    return bad


@pytest.mark.slow
@pytest.mark.parametrize("name", [p.name for p in ippc_pomdp()])
def test_compiled_matches_pyrddlgym(name: str) -> None:
    assert compiled_vs_pyrddlgym(problem(name).folder, 1, n=300, n_actions=2, seed=11) == []
