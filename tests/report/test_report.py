"""The report's reading of logs and evaluations, its numbers, and its HTML/SVG (no browser;
tests/report/test_report_browser.py opens the pages in Chromium)."""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from rospomdp.cli import main
from rospomdp.execution.stats import wilson
from rospomdp.report import ReportInputError, load_inputs, render_html, write_report
from rospomdp.report.data import EpisodeTrace
from rospomdp.report.render import differing_settings, mean_cumulative_reward
from rospomdp.report.svg import distribution_chart, line_chart, nice_ticks

ARMADILLO = str(Path(__file__).resolve().parents[2] / "examples" / "armadillo")
# POMCP: these tests read its root statistics (every root action visited, the full budget
# of simulations; DESPOT's trials go through the best action only and stop when its bounds meet)
FAST = [
    "--solver", "pomcp", "--sims", "300", "--rollout", "random-legal", "--max-steps", "12",
    "--workers", "2",
]  # fmt: skip


@pytest.fixture(scope="module")
def evaluation(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Three seeded ARMadillo episodes: their log folder and the ``eval --json`` output."""
    d = tmp_path_factory.mktemp("eval")
    logs = d / "logs"
    out = d / "eval.json"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["eval", ARMADILLO, "--episodes", "3", *FAST, "--log-dir", str(logs), "--json"])
    assert code == 0
    out.write_text(buf.getvalue())
    return logs, out


def _svgs(page: str) -> list[ET.Element]:
    """Every inline chart, parsed as XML (so escaping mistakes fail here)."""
    return [ET.fromstring(m) for m in re.findall(r"<svg class=\"chart\".*?</svg>", page, re.S)]


def test_log_folder_and_eval_json_agree(evaluation: tuple[Path, Path]) -> None:
    logs, out = evaluation
    from_logs, from_json = load_inputs([logs, out])
    data = json.loads(out.read_text())
    assert [r["seed"] for r in from_logs.rows] == [0, 1, 2]
    for a, b, e in zip(from_logs.rows, from_json.rows, data["per_episode"], strict=True):
        for k in ("seed", "reached_goal", "discounted_return", "total_reward", "steps", "reason"):
            assert a[k] == b[k] == e[k], k
    # the log's traces carry every step: actions as in eval's per-episode actions
    for tr, e in zip(from_logs.traces, data["per_episode"], strict=True):
        assert [s["action"] for s in tr.steps] == e["actions"]
        assert all("P(goal)" in s["belief"] for s in tr.steps)
        assert all(s["planning"]["simulations"] == 300 for s in tr.steps)
    assert from_logs.settings["sims_per_move"] == 300 and from_logs.settings["world"] is None
    p, lo, hi = from_logs.success_interval()
    assert (lo, hi) == wilson(from_logs.successes, 3)
    assert from_logs.summary("discounted_return").mean == pytest.approx(
        data["discounted_return"]["mean"]
    )


def test_page_holds_every_chart_as_valid_svg(evaluation: tuple[Path, Path]) -> None:
    logs, out = evaluation
    evals = load_inputs([logs, out], labels=["logs", "json"])
    page = render_html(evals)
    svgs = _svgs(page)
    kinds = [s.get("data-chart") for s in svgs]
    n_decisions = sum(len(t.steps) for t in evals[0].traces)
    # comparison: success, return, steps, planning time, mean cumulative reward
    assert kinds.count("interval") == 1 and kinds.count("distribution") == 3
    # per logged episode: belief + cumulative reward lines, planning-time bars, a search per step
    assert kinds.count("bar") == 3
    assert kinds.count("hbar") == n_decisions
    assert kinds.count("line") == 1 + 2 * 3
    for s in svgs:
        assert s.findall(".//{http://www.w3.org/2000/svg}*[@class='mark']"), s.get("aria-label")
    assert "http://" not in page.replace("http://www.w3.org/2000/svg", "")
    assert "https://" not in page
    # the eval JSON has no rewards per step: its episodes show a timeline without charts
    assert page.count('class=episode id="ev1-ep') == 3


def test_differing_settings_name_what_changed(evaluation: tuple[Path, Path]) -> None:
    logs, _ = evaluation
    a, b = load_inputs([logs, logs], labels=["a", "b"])
    assert differing_settings([a, b]) == []
    b.settings["sims_per_move"] = 600
    assert differing_settings([a, b]) == ["sims_per_move"]


def test_unfinished_log_is_reported_from_its_steps(
    evaluation: tuple[Path, Path], tmp_path: Path
) -> None:
    logs, _ = evaluation
    lines = (logs / "episode-1.jsonl").read_text().splitlines()
    torn = tmp_path / "torn.jsonl"
    torn.write_text("\n".join(lines[:4]) + "\n" + lines[4][:20])  # 3 steps and a torn line
    (ev,) = load_inputs([torn])
    row = ev.rows[0]
    assert row["steps"] == 3 and row["reason"].startswith("unfinished")
    rewards = [json.loads(x)["reward"] for x in lines[1:4]]
    assert row["total_reward"] == pytest.approx(sum(rewards))
    assert math.isnan(row["discounted_return"])
    assert _svgs(render_html([ev]))


def test_mean_cumulative_reward_keeps_final_totals() -> None:
    def trace(rewards: list[float]) -> EpisodeTrace:
        steps = [{"t": i, "reward": r} for i, r in enumerate(rewards)]
        return EpisodeTrace("x", {}, steps, [], None)

    assert mean_cumulative_reward([trace([1, 2, 3]), trace([10])]) == [5.5, 6.5, 8.0]
    assert mean_cumulative_reward([trace([])]) == []


def test_nice_ticks_cover_the_range_with_round_steps() -> None:
    for lo, hi in ((0, 1), (-3433.7, 291.9), (0.0031, 0.117), (5, 5), (7, 22)):
        t = nice_ticks(lo, hi)
        assert t[0] <= lo and t[-1] >= hi and 2 <= len(t) <= 12
        steps = {round(b - a, 9) for a, b in zip(t, t[1:], strict=False)}
        assert len(steps) == 1
        mant = f"{steps.pop():e}".split("e")[0]
        assert float(mant) in (1.0, 2.0, 5.0)


def test_charts_escape_labels_and_skip_non_finite_values() -> None:
    s = line_chart([("a<b & c", [1, 2, 3], [0.5, math.nan, 1.0])], "step", "P")
    ET.fromstring(s)
    assert "a&lt;b &amp; c" in s
    d = distribution_chart([("x", [1.0, 2.0, math.inf], (1.5, 1.0, 2.0)), ("y", [], None)], "v")
    ET.fromstring(d)
    assert d.count('class="mark"') == 3  # two dots and the mean's interval


def test_bad_inputs_name_the_path_and_what_is_expected(tmp_path: Path) -> None:
    with pytest.raises(ReportInputError, match="no such file"):
        load_inputs([tmp_path / "missing.jsonl"])
    with pytest.raises(ReportInputError, match="no episode logs"):
        load_inputs([tmp_path])
    bad = tmp_path / "x.json"
    bad.write_text('{"a": 1}')
    with pytest.raises(ReportInputError, match="per_episode"):
        load_inputs([bad])
    bad.write_text("{nope")
    with pytest.raises(ReportInputError, match=r"x.json:1: not JSON"):
        load_inputs([bad])
    with pytest.raises(ReportInputError, match="one label per input"):
        load_inputs([bad, bad], labels=["only one"])
    assert main(["report", str(tmp_path / "missing"), "-o", str(tmp_path / "r.html")]) == 2


def test_report_command_and_run_report(evaluation: tuple[Path, Path], tmp_path: Path) -> None:
    logs, out = evaluation
    target = tmp_path / "sub" / "r.html"
    assert main(["report", str(logs), str(out), "-o", str(target), "--max-episodes", "1"]) == 0
    page = target.read_text()
    assert "2 more episode logs not shown in detail" in page
    run_report, run_log = tmp_path / "run.html", tmp_path / "run.jsonl"
    args = ["run", ARMADILLO, "--world", "2", *FAST[:-2], "--report", str(run_report)]
    code = main([*args, "--log", str(run_log), "--log-root", "0"])
    assert code in (0, 3)  # goal reached or not: the report is written either way
    svgs = _svgs(run_report.read_text())
    kinds = [s.get("data-chart") for s in svgs]
    assert kinds.count("hbar") >= 1 and "bar" in kinds
    # --log-root 0 records every action the root considered, not the default top 5
    (ev,) = load_inputs([run_log])
    widest = max(len(s["planning"]["root"]) for s in ev.traces[0].steps)
    assert widest > 5
    bars = [
        len(s.findall(".//{http://www.w3.org/2000/svg}rect"))
        for s in svgs
        if s.get("data-chart") == "hbar"
    ]
    assert max(bars) == widest
    # without --log the run's report comes from a temporary log
    assert main([*args]) in (0, 3)


def test_eval_report_without_logs_uses_the_rows(tmp_path: Path) -> None:
    target = tmp_path / "e.html"
    code = main(["eval", ARMADILLO, "--episodes", "2", *FAST, "--report", str(target), "--json"])
    assert code == 0
    page = target.read_text()
    kinds = [s.get("data-chart") for s in _svgs(page)]
    assert kinds.count("distribution") == 3 and "hbar" not in kinds
    assert "seed 1:" in page


def test_write_report_returns_the_file(evaluation: tuple[Path, Path], tmp_path: Path) -> None:
    logs, _ = evaluation
    seen: list[str] = []
    p = write_report([logs], tmp_path / "r.html", on_file=seen.append)
    assert p.exists() and len(seen) == 3
