"""Episode records and their summary for the quality benchmark.

Returns are summarized as the mean with its standard error (sample standard deviation over
sqrt(n), the figure the POMCP and DESPOT papers report). Search speed is pooled over every
move of every episode: simulations per move = total simulations / total moves, and
simulations per second = total simulations / total planning seconds.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from rospomdp.execution.stats import summarize


@dataclass(frozen=True)
class EpisodeRecord:
    """What one episode did. ``sims`` and ``plan_seconds`` have one entry per move."""

    domain: str
    planner: str
    seed: int
    discounted: float
    undiscounted: float
    steps: int
    sims: tuple[int, ...]
    plan_seconds: tuple[float, ...]
    terminated: bool = False
    lost: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["sims"] = list(self.sims)
        d["plan_seconds"] = list(self.plan_seconds)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> EpisodeRecord:
        known = {f for f in cls.__dataclass_fields__}
        extra = {k: v for k, v in d.items() if k not in known}
        kw = {k: v for k, v in d.items() if k in known}
        kw["sims"] = tuple(int(x) for x in kw.get("sims", ()))
        kw["plan_seconds"] = tuple(float(x) for x in kw.get("plan_seconds", ()))
        kw["extra"] = {**dict(kw.get("extra", {})), **extra}
        return cls(**kw)


@dataclass(frozen=True)
class Summary:
    """One (domain, planner) row of the result table."""

    domain: str
    planner: str
    episodes: int
    mean: float
    stderr: float
    mean_undiscounted: float
    stderr_undiscounted: float
    mean_steps: float
    moves: int
    sims_per_move: float
    sims_per_second: float
    terminated: int
    lost: int

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def summarize_records(records: Sequence[EpisodeRecord]) -> Summary:
    """The summary row of episodes that share a domain and a planner."""
    if not records:
        raise ValueError("no episodes to summarize")
    keys = {(r.domain, r.planner) for r in records}
    if len(keys) != 1:
        raise ValueError(f"records of several (domain, planner) pairs: {sorted(keys)}")
    domain, planner = next(iter(keys))
    disc = summarize([r.discounted for r in records])
    undisc = summarize([r.undiscounted for r in records])
    moves = sum(len(r.sims) for r in records)
    sims = sum(sum(r.sims) for r in records)
    secs = sum(sum(r.plan_seconds) for r in records)
    return Summary(
        domain=domain,
        planner=planner,
        episodes=len(records),
        mean=disc.mean,
        stderr=disc.stderr,
        mean_undiscounted=undisc.mean,
        stderr_undiscounted=undisc.stderr,
        mean_steps=sum(r.steps for r in records) / len(records),
        moves=moves,
        sims_per_move=sims / moves if moves else math.nan,
        sims_per_second=sims / secs if secs > 0 else math.nan,
        terminated=sum(r.terminated for r in records),
        lost=sum(r.lost for r in records),
    )


def group(records: Iterable[EpisodeRecord]) -> dict[tuple[str, str], list[EpisodeRecord]]:
    """Records by (domain, planner), in order of first appearance."""
    out: dict[tuple[str, str], list[EpisodeRecord]] = {}
    for r in records:
        out.setdefault((r.domain, r.planner), []).append(r)
    return out


def speed_ratio(ours: Summary, theirs: Summary) -> float:
    """How many times more simulations per second ``ours`` ran than ``theirs``."""
    if not theirs.sims_per_second > 0:
        return math.nan
    return ours.sims_per_second / theirs.sims_per_second


def discounted_return(rewards: Sequence[float], gamma: float) -> float:
    """sum_t gamma^t r_t."""
    total, g = 0.0, 1.0
    for r in rewards:
        total += g * r
        g *= gamma
    return total


def _pm(mean: float, se: float) -> str:
    if math.isnan(se):
        return f"{mean:8.2f}"
    return f"{mean:8.2f} ± {se:.2f}"


def format_table(rows: Sequence[Summary], published: Mapping[str, str] | None = None) -> str:
    """A fixed-width text table of summary rows (``published``: a note per domain)."""
    w = max([len("planner"), *(len(s.planner) for s in rows)])  # "rospomdp-despot" and longer
    head = (
        f"{'domain':<22} {'planner':<{w}} {'eps':>5} {'discounted return':>19} "
        f"{'undiscounted':>17} {'steps':>6} {'sims/move':>10} {'sims/s':>10} {'ended':>5} "
        f"{'lost':>4}"
    )
    lines = [head, "-" * len(head)]
    for s in rows:
        lines.append(
            f"{s.domain:<22} {s.planner:<{w}} {s.episodes:>5} {_pm(s.mean, s.stderr):>19} "
            f"{_pm(s.mean_undiscounted, s.stderr_undiscounted):>17} {s.mean_steps:>6.1f} "
            f"{s.sims_per_move:>10.0f} {s.sims_per_second:>10.0f} {s.terminated:>5} {s.lost:>4}"
        )
    if published:
        lines.append("")
        for d in dict.fromkeys(s.domain for s in rows):
            if d in published:
                lines.append(f"{d}: published {published[d]}")
    return "\n".join(lines)
