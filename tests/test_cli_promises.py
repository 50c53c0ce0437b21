"""The CLI keeps its promises: distinct exit codes, one ``error:`` line per user error, a
quiet end on a closed pipe, short usage errors, help without duplicates or markup, refused
nonsense values, correct plurals and signs, and a first line that says what a run does."""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rospomdp.cli import app as cli
from rospomdp.cli import common as cli_common
from rospomdp.cli import main
from tests.io.rddl.helpers import GOAL_LESS

ARM = "examples/armadillo"


def without_kernel_note(err: str) -> list[str]:
    """stderr's lines but the note a slow parser build adds (loaded machine, cold kernels)."""
    return [ln for ln in err.splitlines() if not ln.startswith(cli.KERNELS_NOTE)]


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def goal_less(tmp_path) -> str:
    (tmp_path / "coin.rddl").write_text(GOAL_LESS)
    return str(tmp_path / "coin.rddl")


# ---- exit codes -------------------------------------------------------------------------
def test_exit_codes_are_distinct_and_documented():
    codes = [
        cli_common.EXIT_OK,
        cli_common.EXIT_MODEL,
        cli_common.EXIT_ERROR,
        cli_common.EXIT_NOT_REACHED,
    ]
    codes += [cli_common.EXIT_INTERNAL, cli_common.EXIT_INTERRUPTED, cli_common.EXIT_PIPE]
    assert len(set(codes)) == len(codes)
    readme = Path("README.md").read_text()
    for code in codes:
        assert re.search(rf"\| {code} \|", readme), f"exit code {code} not in README's table"
    assert all(str(c) in cli.EPILOG for c in codes)


def test_internal_error_has_its_own_code(capsys, monkeypatch):
    def broken(args: argparse.Namespace) -> int:
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(cli, "cmd_check", broken)
    code, out, err = run(capsys, "check", ARM)
    assert code == cli_common.EXIT_INTERNAL != cli_common.EXIT_NOT_REACHED
    # one line and no traceback (a log line another test's handler adds may precede it)
    assert err.splitlines()[-1].startswith("internal error: ZeroDivisionError")
    assert err.count("internal error") == 1 and "Traceback" not in err


def test_run_stopped_before_the_goal_exits_3(capsys):
    code, out, _ = run(capsys, "run", ARM, "--sims", "300", "--max-steps", "1")
    assert code == cli_common.EXIT_NOT_REACHED == 3
    assert "step limit: 1 step," in out  # not "1 steps"


def test_goal_less_model_at_its_horizon_succeeded(capsys, goal_less, tmp_path):
    code, out, _ = run(capsys, "run", goal_less, "--sims", "200", "--cache-dir", str(tmp_path))
    assert code == 0
    assert "the model has no goal" in out and "3 steps" in out


def test_model_errors_exit_1_usage_errors_exit_2(capsys, tmp_path):
    (tmp_path / "bad.rddl").write_text("domain d { nonsense }")
    code, _, err = run(capsys, "check", str(tmp_path))
    assert code == 1 and err.startswith("error: ") and err.count("\n") == 1
    code, _, err = run(capsys, "check", str(tmp_path / "missing"))
    assert code == 2 and err.splitlines()[-1].startswith("error: argument MODEL:")


# ---- the terminal ---------------------------------------------------------------------
def test_closed_pipe_ends_quietly():
    """``rospomdp check MODEL | head -2``: no 'internal error: BrokenPipeError'. The reader
    is gone before the first write, so every write fails (no race with the pipe's buffer)."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        r = subprocess.run(
            [sys.executable, "-m", "rospomdp.cli", "check", ARM],
            stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=120,
        )  # fmt: skip
    finally:
        os.close(write_end)
    assert without_kernel_note(r.stderr) == [] and r.returncode == cli_common.EXIT_PIPE


def test_bad_flag_value_is_a_short_usage_and_the_error(capsys):
    code, out, err = run(capsys, "run", ARM, "--particles", "many")
    lines = without_kernel_note(err)
    assert code == 2 and out == "" and len(lines) == 2, err
    assert lines[0] == "usage: rospomdp run MODEL [options]"
    assert lines[1].startswith("error: argument --particles: invalid int value: 'many'")


@pytest.mark.parametrize(
    "argv",
    [
        ["eval", ARM, "--episodes", "0"],
        ["eval", ARM, "--workers", "0"],
        ["run", ARM, "--max-steps", "0"],
        ["run", ARM, "--world", "0"],
        ["run", ARM, "--seed", "-1"],
        ["run", ARM, "--goal-belief", "1.5"],
    ],
)
def test_nonsense_values_are_refused(capsys, argv):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert without_kernel_note(err)[-1].startswith(f"error: argument {argv[2]}: expected")


def _help(capsys, *argv: str) -> str:
    with pytest.raises(SystemExit):
        cli.build_parser().parse_args([*argv, "--help"])
    return capsys.readouterr().out


def _flag_paragraphs(text: str) -> dict[str, str]:
    """{flag: its help text} from argparse's help output."""
    out: dict[str, str] = {}
    flag = None
    for line in text.splitlines():
        m = re.match(r"  (-\S+|[A-Z]+)(?: \S+)?(?:  +(.*))?$", line)
        if m:
            flag = m.group(1)
            out[flag] = m.group(2) or ""
        elif flag and line.startswith("      "):
            out[flag] += " " + line.strip()
        else:
            flag = None
    return out


@pytest.mark.parametrize(
    "command", [["run"], ["eval"], ["check"], ["demo"], ["convert"], ["ros", "scaffold"]]
)
def test_help_has_no_markup_and_no_duplicates_outside_the_solver_flags(capsys, command):
    text = _help(capsys, *command)
    mine = text.split("planner (SolverConfig fields)")[0]
    assert "``" not in mine and "%(" not in mine
    paras = {k: v for k, v in _flag_paragraphs(mine).items() if k not in ("-h",)}
    assert all(v.strip() for v in paras.values()), f"flags without help: {paras}"
    texts = list(paras.values())
    assert len(set(texts)) == len(texts), "two flags share one help paragraph"
    assert text.splitlines()[0].count("[") <= 4  # a short usage line, not every flag


def test_eval_episodes_has_help(capsys):
    paras = _flag_paragraphs(_help(capsys, "eval"))
    assert "seeds" in paras["--episodes"] and "default 20" in paras["--episodes"]


def test_eval_table_signs_only_on_returns(capsys):
    code, out, _ = run(
        capsys, "eval", ARM, "--episodes", "1", "--workers", "1", "--sims", "300",
        "--max-steps", "2",
    )  # fmt: skip
    assert code == 0
    assert re.search(r"^steps +2\.00 ±", out, re.M), out
    assert re.search(r"^planning s/decision +\d", out, re.M)
    assert re.search(r"^discounted return +[+-]\d", out, re.M)


def test_run_says_first_what_it_does(capsys):
    code, _, err = run(capsys, "run", ARM, "--sims", "300", "--max-steps", "1", "--world", "2")
    assert without_kernel_note(err)[0] == (
        "rospomdp run: examples/armadillo with despot (300 simulations per decision, "
        "80 particles, seed 0, world 2)"
    )


def test_first_line_comes_before_the_model_is_loaded(tmp_path):
    """The announcement is flushed before loading starts: with a model that fails to read,
    it is still the first line."""
    (tmp_path / "bad.rddl").write_text("domain d { nonsense }")
    r = subprocess.run(
        [sys.executable, "-m", "rospomdp.cli", "run", str(tmp_path)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    first, *rest = without_kernel_note(r.stderr)
    assert first.startswith(f"rospomdp run: {tmp_path} with despot")
    assert r.returncode == 1 and rest[-1].startswith("error: ")


def test_slow_phase_leaves_one_line_off_a_terminal():
    buf = io.StringIO()
    with cli_common.timed_phase("compiled X", after=0.05, stream=buf):
        time.sleep(0.1)
    assert re.fullmatch(r"compiled X: \d+\.\d s\n", buf.getvalue())
    buf = io.StringIO()
    with cli_common.timed_phase("compiled Y", after=5.0, stream=buf):
        pass
    assert buf.getvalue() == ""


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")
def test_slow_phase_shows_a_spinner_on_a_terminal():
    master, slave = os.openpty()
    with os.fdopen(slave, "w") as tty:
        with cli_common.timed_phase("compiling Z", after=0.05, stream=tty):
            time.sleep(0.6)
    import select

    chunks = []
    while select.select([master], [], [], 0.5)[0]:
        try:
            chunks.append(os.read(master, 65536))
        except OSError:  # the slave side is closed and drained
            break
    os.close(master)
    shown = b"".join(chunks).decode(errors="replace")
    assert "compiling Z" in shown and re.search(r"compiling Z: \d+\.\d s", shown)


def test_user_errors_outside_rospomdp_errors_are_one_line(capsys, tmp_path):
    """A path that cannot be written and a malformed executor URL are the user's, not bugs."""
    taken = tmp_path / "taken"
    taken.write_text("")
    code, _, err = run(capsys, "convert", ARM, str(taken))
    assert code == 2 and without_kernel_note(err) == [f"error: {taken}: File exists"]
    code, _, err = run(capsys, "run", ARM, "--executor", "bogus", "--max-steps", "1")
    assert code == 2 and without_kernel_note(err)[-1].startswith("error: executor URL 'bogus'")
    assert "internal error" not in err


def test_version(capsys):
    from rospomdp import __version__

    code, out, _ = run(capsys, "--version")
    assert code == 0 and out == f"rospomdp {__version__}\n"


# ---- the fast exit ----------------------------------------------------------------------
def test_fast_exit_keeps_output_files_and_exit_handlers(tmp_path):
    """``exit_process`` skips the interpreter's teardown, nothing else: buffered output to a
    file, an open log handler and ``atexit`` handlers all land; the code is the one given."""
    out, log, mark = tmp_path / "out.txt", tmp_path / "log.txt", tmp_path / "atexit.txt"
    script = f"""
import atexit, logging, sys
from rospomdp.cli.app import exit_process
logging.basicConfig(filename={str(log)!r}, level=logging.INFO)
atexit.register(lambda: open({str(mark)!r}, "w").write("ran"))
logging.getLogger("x").info("last words")
sys.stdout.write("y" * 100_000)
exit_process(3)
"""
    with out.open("w") as fh:
        r = subprocess.run([sys.executable, "-c", script], stdout=fh, timeout=120)
    assert r.returncode == 3
    assert out.read_text() == "y" * 100_000
    assert log.read_text().strip().endswith("last words")
    assert mark.read_text() == "ran"


def test_a_run_ends_with_its_output_and_episode_log(tmp_path):
    """The ``rospomdp`` executable's fast exit, end to end: stdout sent to a file (block
    buffered) ends with the run's summary and the episode log with its end record."""
    log, out = tmp_path / "episode.jsonl", tmp_path / "stdout.txt"
    argv = ["run", ARM, "--sims", "200", "--max-steps", "2", "--world", "2", "--log", str(log)]
    with out.open("w") as fh:
        r = subprocess.run(
            [sys.executable, "-m", "rospomdp.cli", *argv],
            stdout=fh, stderr=subprocess.PIPE, text=True, timeout=300,
        )  # fmt: skip
    assert r.returncode == cli_common.EXIT_NOT_REACHED, r.stderr
    records = [json.loads(line) for line in log.read_text().splitlines()]
    assert [x["type"] for x in records] == ["header", "step", "step", "end"]
    assert out.read_text().splitlines()[-1].startswith("step limit: 2 steps, total reward")
