"""Compiled-model plumbing: disk cache across processes, determinism, function-pointer use,
observation symbols, hashed observation ids, and errors for what cannot be lowered."""

import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numba import njit, types

from rospomdp.compile import compile_model
from rospomdp.compile.api import INVALID_OBS, LEGAL_FT, RNG, STATE, STEP_FT
from rospomdp.compile.rng import rand01, seed_stream
from rospomdp.errors import ModelError
from rospomdp.model import interpreter as interp
from rospomdp.model.expr import Agg, Const, Fluent, Op, Var
from rospomdp.model.pomdp import CPF, FluentDef
from tests.compile.models import sink_model, with_fluent
from tests.model.toy import toy_model

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def toy(cache_dir):
    return compile_model(toy_model(), cache_dir=cache_dir)


@pytest.fixture(scope="module")
def sink(cache_dir):
    return compile_model(sink_model(), cache_dir=cache_dir)


def _walk(cm, seed, n=300):
    rng = seed_stream(seed)
    s, out = cm.new_state(), cm.new_state()
    cm.init(s, rng)
    trace = []
    for k in range(n):
        a = k * 7 % cm.n_actions
        obs, r, done = cm.step(s, a, out, rng)
        trace.append((a, int(obs), float(r), bool(done), out.tobytes()))
        s, out = out, s
        if done:
            cm.init(s, rng)
    return trace


def test_same_seed_same_sequence(sink):
    assert _walk(sink, 3) == _walk(sink, 3)
    assert _walk(sink, 3) != _walk(sink, 4)


def test_second_process_loads_from_cache(toy, cache_dir):
    code = (
        "import json; from rospomdp.compile import compile_model; "
        "from tests.model.toy import toy_model; "
        f"cm = compile_model(toy_model(), cache_dir={str(cache_dir)!r}); "
        "print(json.dumps([cm.generated, cm.cache_hits, cm.path]))"
    )
    # this tree's sources first (a worktree's child must not import the editable install)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), str(ROOT)])}
    res = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    generated, hits, path = __import__("json").loads(res.stdout.strip().splitlines()[-1])
    assert path == toy.path
    assert generated is False  # no source generation
    assert hits == 3  # step, legal and init came from numba's disk cache: no compilation


def test_cache_dir_from_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("ROSPOMDP_CACHE", str(tmp_path))
    cm = compile_model(toy_model())
    assert Path(cm.path).parent == tmp_path and Path(cm.path).exists()


@njit(types.float64(STEP_FT, LEGAL_FT, STATE, types.int64, types.int64, RNG), cache=True)
def _rollouts(step_fn, legal_fn, s0, n_actions, n, rng):  # pragma: no cover - compiled
    """Random legal rollouts through function pointers, as the solver calls the model."""
    s = s0.copy()
    out = np.empty_like(s)
    total = 0.0
    for _ in range(n):
        a = np.int64(rand01(rng) * n_actions)
        if not legal_fn(s, a):
            continue
        obs, r, done = step_fn(s, a, out, rng)
        total += r + obs
        s, out = out, s
        if done:
            s[:] = s0
    return total


@pytest.fixture(scope="module")
def flaky(cache_dir):
    return compile_model(sink_model(flaky=True), cache_dir=cache_dir)


@pytest.mark.parametrize("which", ["sink", "flaky"])
def test_passable_as_function_pointers(which, sink, flaky):
    """Both code paths: sink (deterministic parametric intermediate, expanded in place)
    compiles without reference counting; flaky (a random one, kept in an array) with it."""
    sink = {"sink": sink, "flaky": flaky}[which]
    text = Path(sink.path).read_text()
    assert ("_nrt=False" in text) == (which == "sink")
    # the in-degree sum became a lookup table (in the fast form, as the denominator it is,
    # a table of its reciprocals)
    assert "TAB_0[" in text or "RCP_0[" in text
    s0 = sink.new_state()
    sink.init(s0, seed_stream(1))
    a = _rollouts(sink.step, sink.legal, s0, sink.n_actions, 5000, seed_stream(9))
    b = _rollouts(sink.step, sink.legal, s0, sink.n_actions, 5000, seed_stream(9))
    # the same loop in Python, calling the dispatchers directly
    rng = seed_stream(9)
    s, out, total = s0.copy(), sink.new_state(), 0.0
    for _ in range(5000):
        act = int(rand01(rng) * sink.n_actions)
        if not sink.legal(s, act):
            continue
        obs, r, done = sink.step(s, act, out, rng)
        total += r + obs
        s, out = out, s
        if done:
            s[:] = s0
    assert a == b == pytest.approx(total, abs=1e-6)


def test_invalid_action(toy):
    s = toy.state_from_dict(interp.initial_worlds(toy.model)[0][1])
    a = toy.action_index("pick(b)")
    assert not toy.legal(s, a)
    out = toy.new_state()
    out[:] = 99
    obs, r, done = toy.step(s, a, out, seed_stream(0))
    assert (obs, r, done) == (INVALID_OBS, -50.0, False) and (out == s).all()


def test_observation_symbols_multi_fluent(sink):
    noop = sink.action_index("noop")
    syms = sink.observation_symbols(noop)
    assert len(syms) == 16 and syms[0] == "ping(c0)=false;ping(c1)=false;ping(c2)=false;alarm=false"
    for i, sym in enumerate(syms):
        assert sink.obs_id(noop, sym) == i and sink.obs_symbol(noop, i) == sym
    probe = next(i for i, n in enumerate(sink.action_names) if n.startswith("probe"))
    assert sink.observation_symbols(probe) == ["false", "true"]  # observes=("alarm",)
    with pytest.raises(ModelError, match="did you mean 'ping"):
        sink.obs_id(noop, "pingg(c0)=true;ping(c1)=false;ping(c2)=false;alarm=false")
    with pytest.raises(ModelError, match="lacks a value"):
        sink.obs_id(noop, "ping(c0)=true")
    with pytest.raises(ModelError, match="not a value"):
        sink.obs_id(probe, "maybe")


def test_hashed_observation_ids(cache_dir):
    """An unbounded int observation gets a 63-bit hash id that obs_id recomputes."""
    m = toy_model()
    count = FluentDef(
        "count",
        (),
        "observ",
        range="int",
        cpf=CPF((), Agg("sum", (("?x", "loc"),), Fluent("at", (Var("?x"),), primed=True))),
    )
    m = with_fluent(m, count)
    cm = compile_model(m, cache_dir=cache_dir)
    move = cm.action_index("move(a)")
    assert cm.coding(move).hashed
    s = cm.state_from_dict(interp.initial_worlds(m)[0][1])
    obs, _, _ = cm.step(s, move, cm.new_state(), seed_stream(0))
    assert obs >= 0 and obs == cm.obs_id(move, "seen=none;count=1")
    with pytest.raises(ModelError, match="hashed"):
        cm.obs_symbol(move, int(obs))


def test_intermediate_fluents_in_dependency_order(cache_dir):
    """``ok`` reads ``luck``, declared after it at the same level: computed first anyway."""
    from rospomdp.model.expr import Bernoulli, and_
    from tests.compile.harness import compare_pair

    m = toy_model()
    luck = FluentDef("luck", (), "interm", cpf=CPF((), Bernoulli(Const(0.5))))
    ok = replace(m.fluents["ok"], cpf=CPF((), and_(Fluent("luck"), Bernoulli(Const(0.9)))))
    m = with_fluent(with_fluent(m, ok), luck)
    cm = compile_model(m, cache_dir=cache_dir)
    s = cm.state_from_dict(interp.initial_worlds(m)[0][1])
    rep = compare_pair(cm, s, cm.action_index("move(a)"), 2000, seed=3)
    assert rep.pvalues and min(rep.pvalues.values()) > 1e-4


def test_refuses_real_state_fluent():
    m = toy_model()
    bad = replace(m.fluents["holding"], range="real", default=0.0)
    with pytest.raises(ModelError, match="'holding' is real-valued"):
        compile_model(with_fluent(m, bad))


def test_refuses_primed_read_in_next_state(tmp_path):
    m = toy_model()
    f = m.fluents["holding"]
    bad = replace(
        f, cpf=CPF((), Op("or", (Fluent("holding"), Fluent("at", (Const(0),), primed=True))))
    )
    with pytest.raises(ModelError, match=r"cannot compile at'\(0\).*next-state CPF of 'holding'"):
        compile_model(with_fluent(m, bad), cache_dir=tmp_path)


def test_refuses_unknown_observes(tmp_path):
    m = toy_model()
    bad = replace(m.actions["sense"], observes=("sen",))
    with pytest.raises(ModelError, match="did you mean 'seen'"):
        compile_model(replace(m, actions={**m.actions, "sense": bad}), cache_dir=tmp_path)


def test_unusable_cache_dir_is_a_clear_error(tmp_path):
    from rospomdp.compile.cache import cache_root
    from rospomdp.errors import RospomdpError

    (tmp_path / "file").write_text("x")
    with pytest.raises(RospomdpError, match="ROSPOMDP_CACHE"):
        cache_root(tmp_path / "file" / "sub")


def test_prune_cache_keeps_the_most_recent(tmp_path):
    from rospomdp.compile import prune_cache

    pyc = tmp_path / "__pycache__"
    pyc.mkdir()
    for k, name in enumerate(("rospomdp_old", "rospomdp_new")):
        (tmp_path / f"{name}.py").write_text("")
        (pyc / f"{name}.step-1.py311.nbi").write_text("")
        os.utime(tmp_path / f"{name}.py", (1000 + k, 1000 + k))
    assert prune_cache(tmp_path, keep=1) == 1
    assert sorted(p.name for p in tmp_path.glob("*.py")) == ["rospomdp_new.py"]
    assert [p.name for p in pyc.iterdir()] == ["rospomdp_new.step-1.py311.nbi"]


def test_random_parametric_intermediate_matches(flaky):
    """Each ``flaky(?c)`` instance is one independent draw per step, read consistently."""
    from tests.compile.harness import compare_pair

    s = flaky.new_state()
    flaky.init(s, seed_stream(2))
    rep = compare_pair(flaky, s, flaky.action_index("noop"), 2000, seed=8)
    assert len(rep.pvalues) >= 5 and min(rep.pvalues.values()) > 1e-4
