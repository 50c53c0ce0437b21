"""Compile progress: ``compiling`` records, their rendering, and ``compile_model``'s report."""

from __future__ import annotations

import io
import logging
import time
from pathlib import Path

import pytest

from rospomdp.compile import compile_model, progress
from rospomdp.compile.progress import CompileTask, compiling, show_compile_progress
from tests.compile.models import sink_model


def records(caplog: pytest.LogCaptureFixture) -> list[tuple[str, str, int]]:
    return [
        (r.compile_phase, r.compile_task.what, r.levelno)  # type: ignore[attr-defined]
        for r in caplog.records
        if r.name == progress.LOGGER_NAME
    ]


def test_records_start_and_done(caplog: pytest.LogCaptureFixture, monkeypatch) -> None:
    caplog.set_level(logging.DEBUG, logger=progress.LOGGER_NAME)
    with compiling("quick thing") as task:
        assert isinstance(task, CompileTask) and task.elapsed is None
    assert task.elapsed is not None and task.elapsed < progress.SLOW_SECONDS
    monkeypatch.setattr(progress, "SLOW_SECONDS", 0.0)
    with compiling("slow thing"):
        pass
    assert records(caplog) == [
        ("start", "quick thing", logging.DEBUG),
        ("done", "quick thing", logging.DEBUG),  # under a second: not reported
        ("start", "slow thing", logging.DEBUG),
        ("done", "slow thing", logging.INFO),
    ]


def test_failed_compile_is_reported_as_failed(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, logger=progress.LOGGER_NAME)
    with pytest.raises(KeyError), compiling("broken"):
        raise KeyError("x")
    assert [p for p, _, _ in records(caplog)] == ["start", "failed"]


def test_plain_stream_gets_one_line_for_slow_compiles_only(monkeypatch) -> None:
    out = io.StringIO()
    handler = show_compile_progress(out)
    try:
        assert not handler.live  # StringIO is not a terminal
        with compiling("fast one"):
            pass
        monkeypatch.setattr(progress, "SLOW_SECONDS", 0.01)
        with compiling("model m (step, 3 branches)"):
            time.sleep(0.03)
    finally:
        handler.remove()
    lines = out.getvalue().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("compiled model m (step, 3 branches) in ")
    assert lines[0].endswith(" s")


def test_live_line_shows_elapsed_time_then_the_result(monkeypatch) -> None:
    out = io.StringIO()
    monkeypatch.setattr(progress, "SLOW_SECONDS", 0.02)
    handler = show_compile_progress(out, live=True, interval=0.01)
    try:
        with compiling("model m (step, 3 branches)"):
            time.sleep(0.3)
    finally:
        handler.remove()
    text = out.getvalue()
    assert "\r\x1b[Kcompiling model m (step, 3 branches) … " in text
    final = text.rsplit("\r\x1b[K", 1)[1]
    assert final.startswith("compiled model m (step, 3 branches) in ") and final.endswith(" s\n")
    lg = logging.getLogger(progress.LOGGER_NAME)
    assert handler not in lg.handlers and lg.propagate


def test_compile_model_reports_what_it_compiles(
    caplog: pytest.LogCaptureFixture, tmp_path: Path
) -> None:
    caplog.set_level(logging.DEBUG, logger=progress.LOGGER_NAME)
    m = sink_model()
    compile_model(m, cache_dir=tmp_path)
    n = len({ga.schema for ga in m.grounding.actions})
    what = f"model {m.name} (step, {n} branch{'es' * (n != 1)})"
    assert [(p, w) for p, w, _ in records(caplog)] == [("start", what), ("done", what)]
