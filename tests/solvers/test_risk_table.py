"""benchmarks/risk_table.py reads real episode logs of bounded and unbounded runs."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

import risk_table  # noqa: E402


def _run(folder: Path, eps: float | None, seeds: range) -> None:
    from rospomdp.execution.loop import EpisodeConfig
    from rospomdp.execution.session import compile_path, run_one
    from rospomdp.solvers import SolverConfig

    c = compile_path(ROOT / "examples" / "armadillo")
    for seed in seeds:
        cfg = SolverConfig(sims_per_move=60, seed=seed, max_invalid_risk=eps)
        run_one(c, "despot", cfg, EpisodeConfig(seed=seed, max_steps=4), world=1,
                log_path=folder / f"episode-{seed}.jsonl")  # fmt: skip


def test_the_table_counts_what_the_logs_say(tmp_path, capsys):
    _run(tmp_path / "bounded", 0.05, range(500, 503))
    _run(tmp_path / "free", None, range(501, 504))
    eps = risk_table.read_episodes(tmp_path / "bounded", range(500, 600))
    s = risk_table.summarize(eps)
    steps = [r for ep in eps for r in ep if r["type"] == "step"]
    assert s["episodes"] == 3 and s["eps"] == 0.05 and s["steps"] == len(steps)
    assert s["max_bounded_risk"] <= 0.05
    assert s["expected_invalid"] == sum(r["planning"]["invalid_risk"] for r in steps)
    assert s["invalid"] == sum(r["observation"] == "invalid" for r in steps)
    assert s["success"] == sum(ep[-1]["reached_goal"] for ep in eps)
    bounded, free = tmp_path / "bounded", tmp_path / "free"
    assert risk_table.main(["--same-seeds", f"b={bounded}", f"f={free}"]) == 0
    out = capsys.readouterr().out
    assert "2 seeds every run finished: 501-502" in out
    rows = [line for line in out.splitlines() if line.startswith("| b ") or line.startswith("| f ")]
    assert len(rows) == 2 and "| 0.05 | 2 |" in rows[0] and "| none | 2 |" in rows[1]
    first = json.loads((bounded / "episode-500.jsonl").read_text().splitlines()[0])
    assert first["solver"]["max_invalid_risk"] == 0.05


def test_poisson_tail():
    assert risk_table.poisson_tail(2.0, 0) == 1.0
    assert abs(risk_table.poisson_tail(2.0, 1) - (1 - math.exp(-2.0))) < 1e-12
    assert abs(risk_table.poisson_tail(2.0, 2) - (1 - 3 * math.exp(-2.0))) < 1e-12
