"""What a report shows, read from what execution wrote: episode logs, ``eval --json`` output,
``eval --log-dir`` folders and ``sweep`` output folders. Nothing here runs a model.

An input becomes one or more ``Evaluation``s (a group of episodes run with one configuration);
each holds per-episode rows (the numbers every input has) and, where a log was written, the
full ``EpisodeTrace`` (every step's action, observation, reward, planning info and belief).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rospomdp.errors import RospomdpError
from rospomdp.execution.log import read_log
from rospomdp.execution.stats import EPISODE_KEYS, Summary, summarize, wilson

#: the columns of one episode's row, in every input kind and in the sweep table
ROW_KEYS = EPISODE_KEYS


class ReportInputError(RospomdpError):
    """A report input is missing or is none of the kinds ``report`` reads."""


@dataclass
class EpisodeTrace:
    """One episode's log: header, steps and events in order, and the end record if any."""

    source: str
    header: dict[str, Any]
    steps: list[dict[str, Any]]
    events: list[dict[str, Any]]
    end: dict[str, Any] | None

    @property
    def seed(self) -> int | None:
        s = self.header.get("config", {}).get("seed")
        return int(s) if s is not None else None

    def planning_times(self) -> list[float]:
        return [float(s.get("planning", {}).get("wall_time", math.nan)) for s in self.steps]

    def row(self) -> dict[str, Any]:
        """The episode's summary row; an unfinished log (no end record) is summed from steps."""
        pt = [t for t in self.planning_times() if math.isfinite(t)]
        rewards = [s["reward"] for s in self.steps if s.get("reward") is not None]
        end = self.end or {}
        return {
            "seed": self.seed,
            "reached_goal": bool(end.get("reached_goal", False)),
            "discounted_return": float(end.get("discounted_return", math.nan)),
            "total_reward": float(end.get("total_reward", sum(rewards))),
            "steps": int(end.get("steps", len(self.steps))),
            "reason": end.get("reason", "unfinished (no end record)"),
            "mean_planning_time": sum(pt) / len(pt) if pt else math.nan,
        }


def trace_from_records(records: list[dict[str, Any]], source: str) -> EpisodeTrace:
    steps = [r for r in records if r.get("type") == "step"]
    events = [r for r in records if r.get("type") == "event"]
    ends = [r for r in records if r.get("type") == "end"]
    return EpisodeTrace(source, records[0], steps, events, ends[-1] if ends else None)


@dataclass
class Evaluation:
    """Episodes run with one configuration: their rows, their logs where there are any, and
    the settings that describe the configuration (shown where they differ between groups)."""

    label: str
    source: str
    rows: list[dict[str, Any]]
    traces: list[EpisodeTrace] = field(default_factory=list)
    settings: dict[str, Any] = field(default_factory=dict)
    decision_times: list[float] = field(default_factory=list)

    @property
    def episodes(self) -> int:
        return len(self.rows)

    @property
    def successes(self) -> int:
        return sum(bool(r["reached_goal"]) for r in self.rows)

    def success_interval(self) -> tuple[float, float, float]:
        n = self.episodes
        lo, hi = wilson(self.successes, n)
        return (self.successes / n if n else math.nan, lo, hi)

    def summary(self, key: str) -> Summary:
        return summarize([float(r[key]) for r in self.rows if _finite(r.get(key))])

    def per_decision_times(self) -> list[float]:
        """Planning seconds of every decision when logs have them, else the episode means."""
        if self.decision_times:
            return self.decision_times
        times = [t for tr in self.traces for t in tr.planning_times() if math.isfinite(t)]
        if times:
            return times
        return [
            float(r["mean_planning_time"])
            for r in self.rows
            if _finite(r.get("mean_planning_time"))
        ]


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def settings_of(header: dict[str, Any]) -> dict[str, Any]:
    """The flat settings of an episode's header: model, world, planner and its fields."""
    out: dict[str, Any] = {"model": header.get("model"), "world": header.get("world")}
    solver = dict(header.get("solver") or {})
    out["planner"] = solver.pop("name", None)
    solver.pop("seed", None)
    out.update(solver)
    cfg = dict(header.get("config") or {})
    cfg.pop("seed", None)
    out.update({k: v for k, v in cfg.items() if k != "particles"})
    return out


def evaluation_from_traces(traces: list[EpisodeTrace], label: str, source: str) -> Evaluation:
    traces = sorted(traces, key=lambda t: (t.seed is None, t.seed or 0, t.source))
    settings = settings_of(traces[0].header) if traces else {}
    return Evaluation(label, source, [t.row() for t in traces], traces, settings)


def evaluation_from_eval_json(data: dict[str, Any], label: str, source: str) -> Evaluation:
    """``eval --json`` output: per-episode rows, and a timeline of actions and observations."""
    rows, traces = [], []
    for ep in data.get("per_episode", []):
        rows.append({k: ep.get(k) for k in ROW_KEYS})
        steps = [
            {"type": "step", "t": t, "action": a, "observation": o, "reward": None}
            for t, (a, o) in enumerate(
                zip(ep.get("actions", []), ep.get("observations", []), strict=False)
            )
        ]
        end = {k: ep.get(k) for k in ROW_KEYS if k != "seed"}
        header = {"type": "header", "config": {"seed": ep.get("seed")}}
        traces.append(EpisodeTrace(f"{source}#seed{ep.get('seed')}", header, steps, [], end))
    return Evaluation(label, source, rows, traces)


def _episode_logs(folder: Path) -> list[Path]:
    return sorted(p for p in folder.glob("*.jsonl") if p.name != "results.jsonl")


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise ReportInputError(f"{path}: cannot read: {e.strerror}") from e
    except json.JSONDecodeError as e:
        raise ReportInputError(
            f"{path}:{e.lineno}: not JSON ({e.msg}); expected `rospomdp eval --json` output "
            "or a sweep's results.json"
        ) from e


def load_sweep(folder: Path, progress: Callable[[str], None] | None = None) -> list[Evaluation]:
    """A ``sweep`` output folder: one evaluation per configuration, with its episode logs."""
    rows = _read_json(folder / "results.json")
    if isinstance(rows, dict):
        rows = rows.get("rows", [])
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(str(r["config"]), []).append(r)
    out = []
    for cfg, rs in groups.items():
        rs.sort(key=lambda r: r["seed"])
        traces = []
        logdir = folder / "logs" / cfg
        for r in rs:
            p = logdir / f"episode-{r['seed']}.jsonl"
            if p.exists():
                traces.append(trace_from_records(read_log(p), str(p)))
                if progress is not None:
                    progress(str(p))
        first = rs[0]
        settings = dict(first.get("settings", {}))
        label = str(first.get("label") or cfg)
        out.append(
            Evaluation(
                label,
                f"{folder}:{cfg}",
                [{k: r[k] for k in ROW_KEYS} for r in rs],
                traces,
                settings,
            )  # fmt: skip
        )
    return out


def load_inputs(
    paths: Iterable[str | Path],
    labels: list[str] | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[Evaluation]:
    """Every input as evaluations, in the order given (a sweep folder gives one per config).

    ``labels`` names the inputs one for one (default: the file or folder name); ``progress``
    is called with each file read, for a progress bar on large inputs.
    """
    inputs = [Path(p) for p in paths]
    if labels and len(labels) != len(inputs):
        raise ReportInputError(
            f"{len(labels)} --label values for {len(inputs)} inputs; give one label per input"
        )
    out: list[Evaluation] = []
    for i, p in enumerate(inputs):
        label = labels[i] if labels else (p.stem if p.is_file() else p.name) or str(p)
        if not p.exists():
            raise ReportInputError(f"{p}: no such file or folder")
        if p.is_dir():
            if (p / "results.json").exists():
                out.extend(load_sweep(p, progress))
                continue
            logs = _episode_logs(p)
            if not logs:
                raise ReportInputError(
                    f"{p}: no episode logs (*.jsonl) and no results.json in this folder; "
                    "expected an `eval --log-dir` or `sweep` output folder"
                )
            traces = []
            for lp in logs:
                traces.append(trace_from_records(read_log(lp), str(lp)))
                if progress is not None:
                    progress(str(lp))
            out.append(evaluation_from_traces(traces, label, str(p)))
        elif p.suffix == ".jsonl":
            out.append(
                evaluation_from_traces([trace_from_records(read_log(p), str(p))], label, str(p))
            )
            if progress is not None:
                progress(str(p))
        else:
            data = _read_json(p)
            if isinstance(data, dict) and "per_episode" in data:
                out.append(evaluation_from_eval_json(data, label, str(p)))
            else:
                raise ReportInputError(
                    f"{p}: a JSON file without 'per_episode'; expected `rospomdp eval --json` "
                    "output (or give an episode log .jsonl, or a folder)"
                )
            if progress is not None:
                progress(str(p))
    return out
