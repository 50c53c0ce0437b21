"""Summarise a folder of episode logs written by ``rospomdp eval --log-dir``.

    .venv/bin/python benchmarks/results/summarize_logs.py DIR [DIR ...]

Prints episodes, goal rate, mean discounted return ± standard error, mean steps, invalid
actions, and how many sense actions preceded the first pick (the paper's behaviour).
"""

from __future__ import annotations

import collections
import json
import math
import sys
from pathlib import Path


def summarize(folder: Path) -> dict:
    rets, steps, goals, invalid = [], [], 0, 0
    senses: collections.Counter[int] = collections.Counter()
    for p in sorted(folder.glob("episode-*.jsonl")):
        recs = [json.loads(line) for line in p.read_text().splitlines() if line.strip()]
        end = next((r for r in recs if r["type"] == "end"), None)
        if end is None:
            continue
        rets.append(end["discounted_return"])
        steps.append(end["steps"])
        goals += bool(end["reached_goal"])
        acts = [r["action"] for r in recs if r["type"] == "step"]
        invalid += sum(r["observation"] == "invalid" for r in recs if r["type"] == "step")
        first = next((i for i, a in enumerate(acts) if a.startswith("pick")), len(acts))
        senses[sum(a.startswith("sense") for a in acts[:first])] += 1
    n = len(rets)
    mean = sum(rets) / n
    se = math.sqrt(sum((r - mean) ** 2 for r in rets) / (n - 1) / n) if n > 1 else math.nan
    return {
        "folder": str(folder),
        "episodes": n,
        "goal": goals,
        "discounted_mean": mean,
        "discounted_stderr": se,
        "steps_mean": sum(steps) / n,
        "invalid_actions": invalid,
        "senses_before_first_pick": dict(sorted(senses.items())),
    }


if __name__ == "__main__":
    for d in sys.argv[1:]:
        print(json.dumps(summarize(Path(d))))
