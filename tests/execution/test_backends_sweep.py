"""Sweep files: the grid they expand to, the errors they give, and resuming on the local
backend (tests/execution/test_backends.py runs the interrupted sweep on Ray)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from rospomdp.cli import main
from rospomdp.execution.sweep import SweepSpecError, load_sweep_spec, run_sweep

ROOT = Path(__file__).resolve().parents[2]


def _spec(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "sweep.yaml"
    p.write_text(text.replace("ARMADILLO", str(ROOT / "examples" / "armadillo")))
    return p


def test_grid_is_models_times_planners_times_settings(tmp_path: Path) -> None:
    spec = load_sweep_spec(
        _spec(
            tmp_path,
            """
models: [ARMADILLO, {path: ARMADILLO, name: w2, world: 2}]
planners: [pomcp, {solver: pomcp, name: c0, ucb_c: 0.0}]
settings: {sims: [100, 200], particles: [40, 80], max_steps: 5}
seeds: {start: 7, count: 3}
""",
        )
    )
    configs = spec.configs()
    assert len(configs) == 2 * 2 * 2 * 2 and len({c.id for c in configs}) == 16
    assert spec.seeds == (7, 8, 9)
    assert spec.output == str(tmp_path / "sweep")  # next to the sweep file, named after it
    c = next(c for c in configs if c.model.name == "w2" and c.planner.name == "c0")
    assert c.settings["world"] == 2 and c.settings["ucb_c"] == 0.0
    job = c.job(8, None, None)
    assert job.world == 2 and job.seed == 8 and job.solver_config.seed == 8
    assert job.solver_config.sims_per_move in (100, 200) and job.solver_config.time_per_move is None
    assert job.config.max_steps == 5 and job.solver_config.particles == job.config.particles
    assert c.label.startswith("w2 c0 sims=")


@pytest.mark.parametrize(
    ("text", "error"),
    [
        ("models: [ARMADILLO]\nsettings: {sim: [1]}", r"unknown setting 'sim' \(did you mean"),
        ("models: [nowhere]", r"models\[0\]: nowhere does not exist"),
        ("models: [ARMADILLO]\nseeds: ten", r"seeds: 'ten'; expected a count"),
        ("models: [ARMADILLO]\nplanner: [pomcp]", r"unknown key 'planner' \(did you mean"),
        ("models: [ARMADILLO]\nplanners: [pomcq]", r"unknown planner 'pomcq'"),
        ("models: [ARMADILLO]\nsettings: {rollout: [nope]}", r"configuration 'rollout=nope'"),
        ("settings: {sims: 1}", r"no models"),
        ("models: [ARMADILLO]\nsettings: {sims: []}", r"sims is an empty list"),
        ("models: [ARMADILLO]\nbackend: dask", r"backend 'dask'"),
        ("models: [ARMADILLO\n", r"sweep.yaml:\d+: not YAML"),
    ],
)
def test_bad_sweep_files_say_where_and_what(tmp_path: Path, text: str, error: str) -> None:
    with pytest.raises(SweepSpecError, match=error):
        load_sweep_spec(_spec(tmp_path, text))


def test_local_sweep_resumes_and_extends(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = """
models: [{path: ARMADILLO, name: plp, world: 2}]
settings: {sims: [150, 300], rollout: random-legal, max_steps: 8}
seeds: SEEDS
workers: 2
"""
    first = run_sweep(load_sweep_spec(_spec(tmp_path, text.replace("SEEDS", "2"))), report=False)
    assert (first.total, first.ran, first.skipped) == (4, 4, 0)
    seen: list[tuple[int, int]] = []
    spec = load_sweep_spec(_spec(tmp_path, text.replace("SEEDS", "3")))
    second = run_sweep(spec, progress=lambda d, t, r: seen.append((d, t)))
    assert (second.total, second.ran, second.skipped) == (6, 2, 4)
    assert seen[0] == (4, 6) and seen[-1] == (6, 6)
    old = {(r["config"], r["seed"]): r for r in first.rows}
    for r in second.rows:
        if (r["config"], r["seed"]) in old:
            assert r == old[(r["config"], r["seed"])]
    with open(second.csv, newline="") as f:
        table = list(csv.DictReader(f))
    assert [(t["sims"], t["seed"]) for t in table] == [
        (s, str(k)) for s in ("150", "300") for k in range(3)
    ]
    assert {t["rollout"] for t in table} == {"random-legal"} and table[0]["world"] == "2"
    assert second.report is not None and "sims=150" in second.report.read_text()
    # a third run has nothing to do, from the command line too
    assert main(["sweep", str(spec.source), "--json", "--no-report"]) == 0
    totals = json.loads(capsys.readouterr().out)
    assert (totals["ran"], totals["skipped"]) == (0, 6)


@pytest.mark.parametrize("path", sorted((ROOT / "benchmarks" / "sweeps").glob("*.yaml")), ids=str)
def test_shipped_sweep_files_load(path: Path) -> None:
    spec = load_sweep_spec(path)
    assert spec.configs() and spec.seeds


def test_model_seeds_despot_settings_and_recorded_search(tmp_path: Path) -> None:
    """A model with its own seeds runs those only; ``despot`` settings reach DespotConfig;
    ``--record-search`` logs each decision's tree without changing the configurations, so a
    sweep run again with it resumes (nothing re-run)."""
    text = """
models: [{path: ARMADILLO, name: own, world: 2, seeds: [5]}, {path: ARMADILLO, name: all}]
planners: [{solver: despot, despot: {scenarios: 50}}]
settings: {sims: 20, max_steps: 2}
seeds: 2
workers: 2
"""
    path = _spec(tmp_path, text)
    spec = load_sweep_spec(path)
    own, every = spec.configs()
    assert own.model.seeds == (5,) and every.model.seeds is None
    assert own.job(5, None, None).solver_config.despot.scenarios == 50
    out = tmp_path / "out"
    assert main(["sweep", str(path), "-o", str(out), "--no-report", "--record-search", "2"]) == 0
    rows = json.loads((out / "results.json").read_text())["rows"]
    assert [(r["model"], r["seed"]) for r in rows] == [("own", 5), ("all", 0), ("all", 1)]
    for r in rows:
        logged = (out / "logs" / r["config"] / f"episode-{r['seed']}.jsonl").read_text()
        steps = [s for s in map(json.loads, logged.splitlines()) if s["type"] == "step"]
        assert steps and all(s["planning"]["search"]["planner"] == "despot" for s in steps)
    again = run_sweep(load_sweep_spec(path).with_overrides(output=str(out)), report=False)
    assert (again.total, again.ran, again.skipped) == (3, 0, 3)
