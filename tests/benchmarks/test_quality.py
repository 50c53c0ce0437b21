"""The quality runner: its statistics on fake returns, its CLI mapping onto SolverConfig, and
one real (tiny) run of the runner through rospomdp's loop."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCH))

import quality  # noqa: E402
from quality_lib.stats import (  # noqa: E402
    EpisodeRecord,
    discounted_return,
    format_table,
    group,
    speed_ratio,
    summarize_records,
)


def fake(
    domain: str, planner: str, seed: int, ret: float, sims: list[int], secs: list[float]
) -> EpisodeRecord:
    return EpisodeRecord(
        domain,
        planner,
        seed,
        ret,
        ret + 1.0,
        len(sims),
        tuple(sims),
        tuple(secs),
        terminated=seed % 2 == 0,
        lost=seed == 3,
    )


def test_summary_of_fake_returns_matches_numpy_and_scipy() -> None:
    rng = np.random.default_rng(7)
    rets = rng.normal(20.0, 4.0, size=37)
    recs = [
        fake("rs", "ours", i, float(r), [100] * (i % 5 + 1), [0.5] * (i % 5 + 1))
        for i, r in enumerate(rets)
    ]
    s = summarize_records(recs)
    assert s.episodes == 37
    assert s.mean == pytest.approx(float(np.mean(rets)))
    assert s.stderr == pytest.approx(float(stats.sem(rets)))  # ddof = 1
    assert s.mean_undiscounted == pytest.approx(float(np.mean(rets)) + 1.0)
    moves = sum(i % 5 + 1 for i in range(37))
    assert s.moves == moves
    assert s.mean_steps == pytest.approx(moves / 37)
    assert s.sims_per_move == pytest.approx(100.0)
    assert s.sims_per_second == pytest.approx(200.0)
    assert s.terminated == 19 and s.lost == 1


def test_speed_is_pooled_over_moves_not_averaged_per_episode() -> None:
    a = fake("rs", "ours", 0, 1.0, [1000], [1.0])  # 1000 sims/s over 1 s
    b = fake("rs", "ours", 1, 1.0, [10, 10, 10], [1.0, 1.0, 1.0])  # 10 sims/s over 3 s
    s = summarize_records([a, b])
    assert s.sims_per_second == pytest.approx(1030 / 4.0)
    assert s.sims_per_move == pytest.approx(1030 / 4)
    theirs = summarize_records([fake("rs", "py", 0, 0.0, [5], [1.0])])
    assert speed_ratio(s, theirs) == pytest.approx((1030 / 4.0) / 5.0)


def test_single_episode_and_mixed_groups() -> None:
    s = summarize_records([fake("t", "p", 0, 3.0, [1], [1.0])])
    assert s.mean == 3.0 and math.isnan(s.stderr)
    with pytest.raises(ValueError, match="several"):
        summarize_records([fake("t", "p", 0, 3.0, [1], [1.0]), fake("u", "p", 0, 3.0, [1], [1.0])])
    with pytest.raises(ValueError, match="no episodes"):
        summarize_records([])
    g = group(
        [
            fake("t", "p", 0, 1, [1], [1]),
            fake("u", "p", 0, 1, [1], [1]),
            fake("t", "p", 1, 1, [1], [1]),
        ]
    )
    assert list(g) == [("t", "p"), ("u", "p")] and len(g[("t", "p")]) == 2


def test_discounted_return_and_record_round_trip() -> None:
    assert discounted_return([10, 0, -1, 10], 0.95) == pytest.approx(10 - 0.95**2 + 10 * 0.95**3)
    r = fake("t", "p", 4, 1.5, [3, 4], [0.1, 0.2])
    back = EpisodeRecord.from_dict(json.loads(json.dumps(r.as_dict())))
    assert back == r


def test_table_has_every_row_and_the_ratio() -> None:
    rows = [
        summarize_records(
            [
                fake(quality.POMDP_PY_DOMAIN, "rospomdp", i, 20.0 + i, [1000], [1.0])
                for i in range(3)
            ]
        ),
        summarize_records(
            [fake(quality.POMDP_PY_DOMAIN, "pomdp_py", i, 10.0, [10], [1.0]) for i in range(2)]
        ),
    ]
    text = quality.report(rows)
    assert "rospomdp" in text and "pomdp_py" in text
    assert "= 100.0x" in text
    assert "21.00 ± 0.58" in text  # mean of 20, 21, 22; sem = 1 / sqrt(3)
    assert "published" in format_table(rows, quality.PUBLISHED)


def test_table_columns_stay_aligned_with_long_planner_names() -> None:
    rows = [
        summarize_records([fake("tag", name, i, -6.0, [100], [1.0]) for i in range(2)])
        for name in ("rospomdp-despot", "pomcp")
    ]
    head, _rule, *body = format_table(rows).splitlines()
    end = head.index("eps") + len("eps")
    assert [line[end - 1] for line in body] == ["2", "2"]  # the episode counts end under "eps"
    assert all(line[end] == " " for line in body)


def test_every_solver_config_field_is_a_flag() -> None:
    from rospomdp.solvers.base import PomcpConfig, SolverConfig

    ap = quality.build_parser()
    ns = ap.parse_args(
        [
            "--solver-ucb-c",
            "7.5",
            "--solver-rollout",
            "random",
            "--solver-max-depth",
            "none",
            "--solver-reuse-tree",
            "false",
            "--solver-max-nodes",
            "4096",
        ]
    )
    over = quality.solver_overrides(ns)
    assert over == {"ucb_c": 7.5, "rollout": "random", "reuse_tree": False, "max_nodes": 4096}
    cfg = SolverConfig.from_settings(over)
    assert cfg.pomcp.ucb_c == 7.5 and cfg.pomcp.reuse_tree is False and cfg.max_depth is None
    flags = {a.dest for a in ap._actions}
    for f in [*SolverConfig.__dataclass_fields__, *PomcpConfig.__dataclass_fields__]:
        if f not in quality._OWN_FIELDS:
            assert f"solver__{f}" in flags, f"{f} has no --solver- flag"
    with pytest.raises(SystemExit):
        ap.parse_args(["--solver-reuse-tree", "maybe"])


def test_rocksample_15_15_models_differ_per_seed(tmp_path: Path) -> None:
    a = quality.model_folder("rocksample_15_15", 1, tmp_path, 100)
    b = quality.model_folder("rocksample_15_15", 2, tmp_path, 100)
    assert a != b and (a / "instance.rddl").read_text() != (b / "instance.rddl").read_text()
    assert quality.model_folder("tag", 5, tmp_path, 100) == quality.D.committed_models()["tag"]
    short = quality.model_folder("tag", 5, tmp_path, 30)
    assert "horizon = 30;" in (short / "instance.rddl").read_text()


@pytest.mark.slow
def test_runner_runs_real_episodes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Two Tag episodes with a fixed simulation budget through rospomdp's own loop, as a
    sweep in a worker process; the same seed run again in this process gives the same
    episode, and running the command again resumes the sweep (nothing left to run)."""
    js = tmp_path / "run.json"
    args = [
        "--domain",
        "tag",
        "--episodes",
        "2",
        "--time",
        "0",
        "--sims",
        "300",
        "--particles",
        "200",
        "--workers",
        "1",
        "--workdir",
        str(tmp_path / "w"),
        "--quiet",
    ]
    assert quality.main([*args, "--json", str(js)]) == 0
    out = json.loads(js.read_text())
    text = capsys.readouterr().out
    assert "tag" in text and "rospomdp" in text and "published" in text
    assert out["summaries"][0]["episodes"] == 2
    for e in out["episodes"]:
        assert 1 <= e["steps"] <= quality.D.HORIZON and all(n == 300 for n in e["sims"])
        assert e["discounted"] <= 10.0
    # the episodes are rows of the sweep's table; the same seed run in this process (the
    # sweep's job, outside any sweep) gives the same episode
    from rospomdp.execution.backends import run_job

    rows = json.loads((tmp_path / "w" / "sweep" / "results.json").read_text())["rows"]
    assert [r["seed"] for r in rows] == [0, 1]
    ns = quality.build_parser().parse_args(args)
    spec = quality.sweep_spec(ns, ["tag"], str(tmp_path / "w"))
    again = run_job(spec.configs()[0].job(1, None, None))
    first = next(e for e in out["episodes"] if e["seed"] == 1)
    assert (again["discounted_return"], again["steps"], again["actions"]) == (
        first["discounted"],
        first["steps"],
        first["extra"]["actions"],
    )
    # run again: nothing is re-run, the same table comes out of the sweep's table
    assert quality.main([*args, "--json", str(tmp_path / "again.json")]) == 0
    assert capsys.readouterr().out.split("\n\n")[0] == text.split("\n\n")[0]
    assert json.loads((tmp_path / "again.json").read_text())["episodes"] == out["episodes"]


@pytest.mark.skipif(
    not (quality.POMDP_PY_VENV / "bin" / "python").exists(),
    reason="no pomdp_py venv: run bash benchmarks/pomdp_py_env.sh",
)
def test_pomdp_py_side_runs_the_same_worlds(tmp_path: Path) -> None:
    """pomdp_py's RockSample(7, 8) through the separate venv: one result per seed, on the true
    rock qualities of our world for that seed, within the step cap."""
    recs = quality.run_pomdp_py(
        [0, 1],
        time_per_move=0.05,
        horizon=3,
        particles=50,
        max_depth=10,
        workers=1,
        workdir=str(tmp_path),
        progress=False,
    )
    assert [r.seed for r in recs] == [0, 1]
    for r in recs:
        assert r.planner == "pomdp_py" and r.domain == quality.POMDP_PY_DOMAIN
        assert 1 <= r.steps <= 3 and len(r.sims) == r.steps and all(n >= 1 for n in r.sims)
        assert all(0.04 < t < 5.0 for t in r.plan_seconds)
    compiled = quality.compiled_model(quality.D.committed_models()[quality.POMDP_PY_DOMAIN])
    goods = [quality.true_rock_qualities(compiled, s) for s in (0, 1, 2, 3)]
    assert all(len(g) == 8 for g in goods) and len({tuple(g) for g in goods}) > 1


def test_merge_pools_chunks_and_refuses_mixed_settings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Two chunks of seeds print one row of all their episodes; a chunk with other settings
    or a repeated seed is refused with the reason."""

    def chunk(name: str, seeds: list[int], settings: dict) -> Path:
        recs = [fake("tag", "rospomdp", s, -float(s), [10], [0.1]) for s in seeds]
        p = tmp_path / name
        p.write_text(json.dumps({"settings": settings, "episodes": [r.as_dict() for r in recs]}))
        return p

    same = {"time": 1.0, "solver": {"prior_visits": 10}}
    a, b = chunk("a.json", [0, 1], same), chunk("b.json", [2, 3], same)
    assert quality.main(["--merge", str(a), str(b)]) == 0
    row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("tag"))
    assert row.split()[2] == "4" and "-1.50" in row
    other = chunk("c.json", [4], {"time": 0.5, "solver": {}})
    with pytest.raises(SystemExit, match="other settings"):
        quality.main(["--merge", str(a), str(other)])
    with pytest.raises(SystemExit, match="seed 1 of tag"):
        quality.main(["--merge", str(a), str(chunk("d.json", [1], same))])
