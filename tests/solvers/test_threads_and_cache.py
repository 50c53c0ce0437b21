"""Root-parallel threads (deterministic, budget split, stats merged) and the kernels' disk
cache key (it covers every file their compiled code comes from)."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np

from rospomdp.belief import ParticleBelief
from rospomdp.compile.rng import seed_stream
from rospomdp.solvers import SolverConfig, make_planner
from rospomdp.solvers import kernel_cache as KC
from tests.solvers import pomdp_toys as T

PKG = Path(KC.__file__).resolve().parents[1]


def test_pomcp_threads_split_the_budget_and_repeat():
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 100, seed_stream(1))
    cfg = SolverConfig(sims_per_move=3001, seed=5, threads=2)
    infos = [make_planner("pomcp", m, cfg).plan(b)[1] for _ in range(2)]
    assert infos[0].simulations == 3001  # 1501 + 1500
    assert infos[0].action == infos[1].action
    assert np.array_equal(infos[0].n, infos[1].n)
    assert np.allclose(np.nan_to_num(infos[0].q), np.nan_to_num(infos[1].q))


def test_pomcp_worker_zero_is_the_single_thread_search():
    """Worker 0 keeps the single-threaded stream: its tree equals a 1-thread search of its
    share of the budget."""
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 100, seed_stream(2))
    two = make_planner("pomcp", m, SolverConfig(sims_per_move=2000, seed=9, threads=2))
    one = make_planner("pomcp", m, SolverConfig(sims_per_move=1000, seed=9))
    two.plan(b)
    one.plan(b)
    assert two.root_children() == one.root_children()


def test_pomcp_threads_reuse_every_tree():
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 100, seed_stream(3))
    p = make_planner("pomcp", m, SolverConfig(sims_per_move=2000, seed=1, threads=2))
    a, _ = p.plan(b)
    assert p.update(a, 0) is True
    assert all(w.tree.root == 0 for w in p._workers())


def _rospomdp_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("rospomdp"):
            out.add(node.module)
    return out


def test_cache_key_lists_every_source_of_the_kernels():
    """Every rospomdp module a kernel file imports is itself in KERNEL_SOURCES (or is the
    cache module): numba would not notice a change there."""
    listed = {rel for rel in KC.KERNEL_SOURCES}
    for rel in KC.KERNEL_SOURCES:
        if not rel.startswith("solvers/"):
            continue
        for mod in _rospomdp_imports(PKG / rel):
            dep = mod.removeprefix("rospomdp.").replace(".", "/") + ".py"
            assert dep in listed or dep == "solvers/kernel_cache.py", (rel, dep)


def test_cache_stamp_changes_with_any_source(tmp_path, monkeypatch):
    before = KC.sources_digest()
    fake = tmp_path / "rospomdp"
    for rel in KC.KERNEL_SOURCES:
        (fake / rel).parent.mkdir(parents=True, exist_ok=True)
        (fake / rel).write_bytes((PKG / rel).read_bytes())
    monkeypatch.setattr(KC, "_PKG", fake)
    assert KC.sources_digest() == before
    (fake / "compile/rng.py").write_text((PKG / "compile/rng.py").read_text() + "\n# edit\n")
    assert KC.sources_digest() != before
