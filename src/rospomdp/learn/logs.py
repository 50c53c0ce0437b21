"""Episode logs as learning data, checked line by line.

A log teaches the model only if it is whole and belongs to a model of the same structure.
``read_episodes`` returns the usable episodes and a ``Problem`` (file, line, what) for every
log it skipped: unreadable or torn lines, a header of another model (its ``model_hash`` is
neither the model's nor one of ``accepted_hashes``), no ``end`` record (truncated), step
numbers out of order, unknown actions or observation symbols (hand-edited). What the steps
say that the model cannot explain is found later, by the smoother (``estimate``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rospomdp.errors import RospomdpError
from rospomdp.execution.log import LOG_VERSION


@dataclass(frozen=True)
class Problem:
    file: str
    line: int
    what: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.what}"


@dataclass
class Step:
    line: int
    action: int
    schema: str
    obs_id: int
    symbol: str
    reward: float | None
    duration: float | None


@dataclass
class EpisodeData:
    file: str
    episode: str
    model_hash: str
    steps: list[Step] = field(default_factory=list)


def _records(path: Path) -> tuple[list[tuple[int, dict[str, Any]]], Problem | None]:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        return [], Problem(str(path), 1, f"cannot read the log: {e}")
    out: list[tuple[int, dict[str, Any]]] = []
    lines = text.split("\n")
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as e:
            torn = i == len(lines)
            what = "a torn last line (the log was cut off)" if torn else f"not JSON ({e.msg})"
            return out, Problem(str(path), i, what)
        if not isinstance(rec, dict):
            return out, Problem(str(path), i, "a record is not a JSON object")
        out.append((i, rec))
    return out, None


def read_episodes(
    paths: list[str | Path], compiled: Any, accepted_hashes: set[str] | None = None
) -> tuple[list[EpisodeData], list[Problem]]:
    """The usable episodes of ``paths`` (files, or folders of ``*.jsonl``) and the problems."""
    hashes = {compiled.model_hash, *(accepted_hashes or set())}
    index = {n: i for i, n in enumerate(compiled.action_names)}
    files: list[Path] = []
    for p in map(Path, paths):
        files.extend(sorted(p.glob("*.jsonl")) if p.is_dir() else [p])
    episodes: list[EpisodeData] = []
    problems: list[Problem] = []
    seen: dict[str, str] = {}
    for f in files:
        ep, prob = _episode(f, compiled, hashes, index)
        if prob is None and ep is not None and ep.episode in seen:
            prob = Problem(
                str(f), 1, f"episode {ep.episode} was already read from {seen[ep.episode]}"
            )
        if prob is not None:
            problems.append(prob)
            continue
        assert ep is not None
        seen[ep.episode] = str(f)
        episodes.append(ep)
    return episodes, problems


def _episode(
    f: Path, compiled: Any, hashes: set[str], index: dict[str, int]
) -> tuple[EpisodeData | None, Problem | None]:
    recs, prob = _records(f)
    if prob is not None:
        return None, prob
    if not recs:
        return None, Problem(str(f), 1, "empty log")
    line0, head = recs[0]
    if head.get("type") != "header":
        return None, Problem(str(f), line0, "an episode log starts with a header record")
    if head.get("version") != LOG_VERSION:
        return None, Problem(
            str(f), line0, f"log version {head.get('version')!r}, expected {LOG_VERSION}"
        )
    h = head.get("model_hash")
    if h not in hashes:
        return None, Problem(
            str(f),
            line0,
            f"written for model {head.get('model')!r} with hash {h}, not this model "
            f"({compiled.model_hash}); if that model has the same structure, pass it with "
            "--logs-model",
        )
    ep = EpisodeData(str(f), str(head.get("episode", f.name)), str(h))
    ended = False
    for line, r in recs[1:]:
        kind = r.get("type")
        if ended:
            return None, Problem(str(f), line, "a record after the end record")
        if kind == "end":
            ended = True
            if r.get("steps") is not None and r["steps"] != len(ep.steps):
                return None, Problem(
                    str(f),
                    line,
                    f"the end record says {r['steps']} steps, the log has {len(ep.steps)}",
                )
            continue
        if kind != "step":
            continue
        if r.get("status") != "ok":
            continue  # the executor failed: no observation (the loop stops after it)
        t = r.get("t")
        if t != len(ep.steps):
            return None, Problem(str(f), line, f"step t={t!r} where t={len(ep.steps)} was expected")
        name = r.get("action")
        a = index.get(name) if isinstance(name, str) else None
        if a is None:
            return None, Problem(str(f), line, f"unknown action {name!r} for this model")
        sym = r.get("observation")
        try:
            oid = int(compiled.obs_id(a, str(sym)))
        except (RospomdpError, KeyError, ValueError) as e:
            return None, Problem(str(f), line, f"observation {sym!r} of {name}: {e}")
        rew = r.get("reward")
        dur = r.get("duration")
        if rew is not None and not isinstance(rew, int | float):
            return None, Problem(str(f), line, f"reward {rew!r} is not a number")
        if dur is not None and (not isinstance(dur, int | float) or dur < 0):
            return None, Problem(str(f), line, f"duration {dur!r} is not a number >= 0")
        schema = compiled.ground_actions[a].schema
        ep.steps.append(
            Step(line, a, schema, oid, str(sym), None if rew is None else float(rew), dur)
        )
    if not ended:
        last = recs[-1][0]
        return None, Problem(str(f), last, "no end record: the episode was cut off (truncated log)")
    return ep, None
