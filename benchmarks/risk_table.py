"""The risk-bound table: invalid actions, success and return of runs with and without
``--max-invalid-risk``, read from their episode logs (``rospomdp eval ... --log-dir DIR``).

For each log folder (``LABEL=DIR``): the episodes whose seeds are in ``--seeds`` (default
500-599), the invalid actions executed (observation ``invalid``) per 200 episodes, the success
rate, the mean discounted return (± standard error), and for bounded runs the check of the
bound: the largest believed invalid probability of an executed action that was not a logged
fallback, the fallbacks, and the sum of the bounded actions' believed invalid probabilities
(the expected number of invalid ones) beside the number observed, with the Poisson chance of
seeing at least that many. Logs without the believed
probability (runs from before the risk bound) show "-" there.

    python benchmarks/risk_table.py none-w1=LOGS/arm1s-w1 eps0.05-w1=LOGS/risk-0.05-w1 ...
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any


def read_episodes(folder: Path, seeds: range) -> list[list[dict[str, Any]]]:
    """The records of each finished episode in ``folder`` whose seed is in ``seeds``."""
    out = []
    for path in sorted(folder.glob("*.jsonl")):
        recs = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        if not recs or recs[0].get("type") != "header" or recs[-1].get("type") != "end":
            continue
        if recs[0]["config"]["seed"] in seeds:
            out.append(recs)
    return out


def summarize(episodes: list[list[dict[str, Any]]]) -> dict[str, Any]:
    n = len(episodes)
    steps = [r for ep in episodes for r in ep if r.get("type") == "step"]
    ends = [ep[-1] for ep in episodes]
    rets = [e["discounted_return"] for e in ends]
    mean = sum(rets) / n if n else math.nan
    var = sum((x - mean) ** 2 for x in rets) / (n - 1) if n > 1 else math.nan
    fallbacks = sum(
        1
        for ep in episodes
        for r in ep
        if r.get("type") == "event" and r.get("event") == "risk_fallback"
    )
    bounded = [s for s in steps if not s["planning"].get("risk_fallback", False)]
    risks = [s["planning"].get("invalid_risk") for s in bounded]
    known = [p for p in risks if p is not None]
    have_risk = bool(steps) and len(known) == len(risks)
    return {
        "episodes": n,
        "invalid": sum(s["observation"] == "invalid" for s in steps),
        "success": sum(bool(e["reached_goal"]) for e in ends),
        "mean": mean,
        "stderr": math.sqrt(var / n) if n > 1 else math.nan,
        "eps": ep0_eps(episodes),
        "max_bounded_risk": max(known) if have_risk else None,
        "fallbacks": fallbacks if have_risk else None,
        "expected_invalid": sum(known) if have_risk else None,
        "observed_invalid": sum(s["observation"] == "invalid" for s in bounded)
        if have_risk
        else None,
        "steps": len(steps),
    }


def ep0_eps(episodes: list[list[dict[str, Any]]]) -> float | None:
    """The run's bound, from the first episode's header (None: unbounded)."""
    return episodes[0][0]["solver"].get("max_invalid_risk") if episodes else None


def poisson_tail(mean: float, k: int) -> float:
    """P(X >= k) for X ~ Poisson(mean): how surprising k invalid bounded actions are when
    their believed probabilities sum to ``mean`` (independent steps, small probabilities)."""
    return 1.0 - sum(math.exp(-mean) * mean**i / math.factorial(i) for i in range(k))


def table(rows: list[tuple[str, dict[str, Any]]]) -> str:
    head = (
        "| run | EPS | episodes | invalid / 200 ep. | success | mean discounted return | "
        "max believed risk (not fallback) | fallbacks | bounded: expected / observed invalid "
        "(P[>= observed]) |"
    )
    lines = [head, "|" + "---|" * 9]
    for label, s in rows:
        n = s["episodes"]
        per200 = 200 * s["invalid"] / n if n else math.nan
        risk = "-" if s["max_bounded_risk"] is None else f"{s['max_bounded_risk']:.3f}"
        fb = "-" if s["fallbacks"] is None else str(s["fallbacks"])
        exp = (
            "-"
            if s["expected_invalid"] is None
            else f"{s['expected_invalid']:.2f} / {s['observed_invalid']} "
            f"(p = {poisson_tail(s['expected_invalid'], s['observed_invalid']):.2f})"
        )
        eps = "none" if s["eps"] is None else f"{s['eps']:g}"
        lines.append(
            f"| {label} | {eps} | {n} | {per200:.1f} ({s['invalid']} in {n}) | "
            f"{s['success']}/{n} | {s['mean']:+.1f} ± {s['stderr']:.1f} | {risk} | {fb} | {exp} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", metavar="LABEL=DIR", help="a run's label and log folder")
    p.add_argument("--seeds", default="500-599", help="seed range FIRST-LAST (default 500-599)")
    p.add_argument(
        "--same-seeds",
        action="store_true",
        help="only the seeds every run has finished (a side-by-side of unfinished runs)",
    )
    args = p.parse_args(argv)
    first, last = (int(x) for x in args.seeds.split("-"))
    runs = []
    for run in args.runs:
        label, _, folder = run.partition("=")
        eps = read_episodes(Path(folder), range(first, last + 1))
        if not eps:
            sys.stderr.write(f"{folder}: no finished episode with a seed in {args.seeds}\n")
            return 1
        runs.append((label, eps))
    if args.same_seeds:
        common = set.intersection(*({ep[0]["config"]["seed"] for ep in eps} for _, eps in runs))
        runs = [
            (label, [ep for ep in eps if ep[0]["config"]["seed"] in common]) for label, eps in runs
        ]
        seeds = sorted(common)
        if not seeds:
            sys.stderr.write("no seed was finished by every run\n")
            return 1
        span = f"{seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else seeds
        sys.stdout.write(f"{len(seeds)} seeds every run finished: {span}\n\n")
    sys.stdout.write(table([(label, summarize(eps)) for label, eps in runs]) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
