"""Reports opened in a real headless Chromium: no console error, no network request, every
chart drawn with a non-empty box and marks, and a screenshot saved (to
``$ROSPOMDP_SCREENSHOTS`` when set, else the test's temporary folder).

The ARMadillo report is both worlds, 20 seeded episodes each; the comparison report is two
planner configurations on world 2. Needs Debian's ``chromium`` (scripts/setup.sh installs it
as root) and the ``websockets`` package (dev extra).
"""

from __future__ import annotations

import contextlib
import io
import os
import re
from pathlib import Path
from typing import Any

import pytest

from rospomdp.cli import main

pytest.importorskip("websockets")
from tests.report.cdp import CHART_PROBE, CHROMIUM, Chromium

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not os.access(CHROMIUM, os.X_OK),
        reason=f"{CHROMIUM} missing: run scripts/setup.sh as root (apt-get install chromium)",
    ),
]

ARMADILLO = str(Path(__file__).resolve().parents[2] / "examples" / "armadillo")
# POMCP: the comparison is of its root-particles setting
SETTINGS = ["--solver", "pomcp", "--sims", "5000", "--root-particles", "1000", "--workers", "2"]


def _eval(log_dir: Path, *extra: str) -> dict[str, Any]:
    import json

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert (
            main(["eval", ARMADILLO, *SETTINGS, "--log-dir", str(log_dir), "--json", *extra]) == 0
        )
    return json.loads(buf.getvalue())


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("armadillo")
    out = {}
    for w in (1, 2):
        out[f"w{w}"] = d / f"world{w}"
        _eval(out[f"w{w}"], "--world", str(w), "--episodes", "20")
    out["w2-plain"] = d / "world2-root0"
    _eval(out["w2-plain"], "--world", "2", "--episodes", "10", "--root-particles", "0")
    return out


def _shots(tmp_path: Path) -> Path:
    d = Path(os.environ.get("ROSPOMDP_SCREENSHOTS") or tmp_path)
    d.mkdir(parents=True, exist_ok=True)
    return d


def _open_and_check(browser: Chromium, page: Path) -> list[dict[str, Any]]:
    """Open ``page``; require no console error or request, and every chart non-empty."""
    browser.open(page)
    charts = browser.eval(CHART_PROBE)
    assert browser.console_errors == []
    assert browser.requests == [], "the report fetched something from the network"
    assert charts, "no chart on the page"
    empty = [c for c in charts if c["width"] <= 0 or c["height"] <= 0 or c["marks"] == 0]
    assert empty == [], f"{len(empty)} of {len(charts)} charts drew nothing: {empty[:3]}"
    # the page's own script works: collapse all, then expand all again
    assert browser.eval(
        "document.getElementById('collapse-all').click();"
        "Array.from(document.querySelectorAll('details')).every(d => !d.open)"
    )
    assert browser.eval(
        "document.getElementById('expand-all').click();"
        "Array.from(document.querySelectorAll('details')).every(d => d.open)"
    )
    assert browser.console_errors == []
    return charts


def _screenshots(browser: Chromium, shots: Path, name: str, episode: str) -> list[Path]:
    browser.eval(
        "document.getElementById('collapse-all').click();"
        f"const e = document.getElementById('{episode}'); e.open = true;"
        "e.querySelectorAll('details.decision')[0].open = true; 1"
    )
    top = browser.screenshot(shots / f"{name}-overview.png", max_height=2000)
    ep = browser.screenshot(shots / f"{name}-episode.png", selector=f"#{episode}", max_height=2400)
    for p in (top, ep):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    return [top, ep]


def test_armadillo_report_renders_in_chromium(runs: dict[str, Path], tmp_path: Path) -> None:
    page = tmp_path / "armadillo.html"
    args = ["report", str(runs["w1"]), str(runs["w2"]), "-o", str(page)]
    assert (
        main(
            [
                *args,
                "--label",
                "world 1 (can at the corridor)",
                "--label",
                "world 2 (outside lab 211)",
            ]
        )
        == 0
    )
    with Chromium(height=1000) as browser:
        charts = _open_and_check(browser, page)
        kinds = [c["kind"] for c in charts]
        episodes = 40
        beliefs = [c for c in charts if c["label"] == "P (belief)"]
        assert len(beliefs) == episodes
        # each belief chart draws P(goal) and the can's two locations
        assert all(c["marks"] == 3 for c in beliefs)
        assert kinds.count("bar") == episodes  # planning time per decision, per episode
        n_steps = browser.eval("document.querySelectorAll('details.decision').length")
        assert kinds.count("hbar") == n_steps >= 2 * 20 * 5
        assert kinds.count("interval") == 1 and kinds.count("distribution") == 3
        _screenshots(browser, _shots(tmp_path), "armadillo", "ev1-ep0")


def test_two_configuration_comparison_renders(runs: dict[str, Path], tmp_path: Path) -> None:
    page = tmp_path / "compare.html"
    labels = ["--label", "root-particles 0", "--label", "root-particles 1000"]
    assert main(["report", str(runs["w2-plain"]), str(runs["w2"]), "-o", str(page), *labels]) == 0
    html = page.read_text()
    # the comparison table names the setting that differs
    assert "<th>root_particles</th>" in html
    with Chromium(height=1000) as browser:
        _open_and_check(browser, page)
        compare = browser.eval(
            "Array.from(document.querySelectorAll('#compare svg.chart')).map(s => s.dataset.chart)"
        )
        assert sorted(compare) == [
            "distribution",
            "distribution",
            "distribution",
            "interval",
            "line",
        ]
        # both configurations are drawn on each shared chart (one row / line each)
        rows = browser.eval(
            "Array.from(document.querySelectorAll('#compare svg.chart[data-chart=distribution]'))"
            ".map(s => new Set(Array.from(s.querySelectorAll('circle.mark')).map(m => m.getAttribute('fill'))).size)"
        )
        assert all(r >= 2 for r in rows)
        _screenshots(browser, _shots(tmp_path), "compare", "ev0-ep0")


def test_recorded_search_expands_in_chromium(tmp_path: Path) -> None:
    """An evaluation run with ``--record-search``: each decision's tree opens branch by branch
    (action, then observation, then the actions under it), each branch non-empty."""
    logs = tmp_path / "logs"
    _eval(logs, "--world", "2", "--episodes", "2", "--record-search", "3", "--record-depth", "3")
    page = tmp_path / "search.html"
    assert main(["report", str(logs), "-o", str(page), "--label", "world 2, recorded search"]) == 0
    with Chromium(height=1000) as browser:
        _open_and_check(browser, page)
        trees = browser.eval("document.querySelectorAll('div.search-tree').length")
        assert trees == browser.eval("document.querySelectorAll('details.decision').length") > 0
        # collapse everything, open the first episode's first decision, then click open its
        # first action branch and the first observation under it
        opened = browser.eval(
            """(() => {
              document.getElementById('collapse-all').click();
              const ep = document.getElementById('ev0-ep0'); ep.open = true;
              const dec = ep.querySelector('details.decision'); dec.open = true;
              const act = dec.querySelector('div.search-tree details.branch');
              act.querySelector('summary').click();
              const obs = act.querySelector('details.branch');
              obs.querySelector('summary').click();
              const box = el => el.querySelector(':scope > ul.tree').getBoundingClientRect();
              const items = el => el.querySelectorAll(':scope > ul.tree > li').length;
              return {act: [act.open, items(act), box(act).height],
                      obs: [obs.open, items(obs), box(obs).height],
                      text: obs.querySelector(':scope > ul.tree').innerText};
            })()"""
        )
        for key in ("act", "obs"):
            is_open, items, height = opened[key]
            assert is_open and items >= 1 and height > 0, (key, opened)
        assert re.search(r"n=\d+ Q=-?\d", opened["text"]), opened["text"]
        assert browser.console_errors == [] and browser.requests == []
        shot = browser.screenshot(
            _shots(tmp_path) / "search-tree.png", selector="#ev0-ep0 details.decision"
        )
        assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 5_000
