"""Episode logs and evaluations -> one self-contained HTML report (reads logs only).

``write_report(paths, out)`` is what ``rospomdp report`` and ``run/eval --report`` call.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from rospomdp.report.data import Evaluation, ReportInputError, load_inputs
from rospomdp.report.render import render_html

__all__ = ["Evaluation", "ReportInputError", "load_inputs", "render_html", "write_report"]


def write_report(
    paths: Sequence[str | Path],
    out: str | Path,
    labels: list[str] | None = None,
    title: str = "rospomdp report",
    max_episodes: int = 50,
    on_file: Callable[[str], None] | None = None,
) -> Path:
    """Read every input (``on_file`` is called per file read) and write the page to ``out``."""
    evals = load_inputs(paths, labels, progress=on_file)
    page = render_html(evals, title=title, max_episodes=max_episodes)
    target = Path(out)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(page, encoding="utf-8")
    return target
