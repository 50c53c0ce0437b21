"""Bounded model input: nesting and grounded sizes are refused before the work, with the file,
the line, the size the model would reach and the variable that raises the limit."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from rospomdp.errors import ModelError
from rospomdp.io.loader import load_model
from rospomdp.io.plp import read_plp_folder
from rospomdp.model.check import check_model
from rospomdp.model.expr import Agg, Const, Fluent, Op, Var
from rospomdp.model.limits import Limits, depth, expanded_size
from tests.io.plp.conftest import Folder

INNER = '<predicate_condition name="door_is_open"><field value="?location1"/></predicate_condition>'
ANCHOR = f"      {INNER}\n    </OR>"


def _nested_not(folder: Folder, k: int) -> int:
    deep = "<not_condition>" * k + INNER + "</not_condition>" * k
    return folder.edit("robot_navigation.xml", ANCHOR, deep + "\n    </OR>")


def test_depth_and_expanded_size_are_measured_without_recursion():
    e: Op | Fluent = Fluent("f", (Var("?x"),))
    for _ in range(5000):
        e = Op("not", (e,))
    assert depth(e) == 5002  # 5000 nots, the fluent, its argument
    sizes = {"t": 7}

    class M:
        types = {"t": type("T", (), {"objects": tuple(range(sizes["t"]))})()}

    agg = Agg("sum", (("?x", "t"), ("?y", "t")), Op("+", (Const(1), Var("?x"))))
    assert expanded_size(agg, M()) == 1 + 49 * 3  # type: ignore[arg-type]


def test_plp_300_nested_not_conditions_refused_at_their_line(ours: Folder):
    line = _nested_not(ours, 300)
    assert (ours.path / "robot_navigation.xml").stat().st_size < 20_000
    with pytest.raises(ModelError) as info:
        read_plp_folder(ours.path)
    e = info.value
    assert e.src is not None and e.src.file.endswith("robot_navigation.xml")
    assert e.src.line == line
    text = str(e)
    assert "would reach 305, above the limit of 150" in text
    assert "ROSPOMDP_MAX_DEPTH=305" in text


def test_plp_nesting_below_the_limit_reads_checks_and_compiles(ours: Folder, tmp_path: Path):
    """A condition just inside the limit runs through every recursive walk of the pipeline
    (state fluents in it, so folding cannot flatten it)."""
    from rospomdp.compile import compile_model
    from rospomdp.model.limits import depth

    s = INNER
    other = '<predicate_condition name="near"><field value="?robot"/><field value="?location2"/></predicate_condition>'
    for i in range(140):
        tag = "OR" if i % 2 else "AND"
        s = f"<{tag}>{other if i % 3 else INNER}{s}</{tag}>"
    ours.edit("robot_navigation.xml", ANCHOR, s + "\n    </OR>")
    model = read_plp_folder(ours.path)
    assert 140 < depth(model.actions["robot_navigation"].precondition) <= 150
    check_model(model)
    assert model.content_hash
    compile_model(model, cache_dir=str(tmp_path / "cache"))


def test_raised_depth_limit_reads_the_deep_file(ours: Folder, monkeypatch: pytest.MonkeyPatch):
    _nested_not(ours, 300)
    read_plp_folder(ours.path, limits=Limits(max_depth=400))
    monkeypatch.setenv("ROSPOMDP_MAX_DEPTH", "400")
    read_plp_folder(ours.path)


def test_plp_six_extra_location_parameters_refused_within_seconds(ours: Folder):
    extra = "".join(
        f'      <param name="?l{i}"><field value="discrete_location"/></param>\n' for i in range(6)
    )
    ours.edit(
        "robot_navigation.xml", "    </execution_parameters>", extra + "    </execution_parameters>"
    )
    t0 = time.perf_counter()
    with pytest.raises(ModelError) as info:
        load_model(ours.path)
    assert time.perf_counter() - t0 < 30  # today: minutes, then MemoryError
    e = info.value
    assert e.src is not None and e.src.file.endswith("robot_navigation.xml") and e.src.line == 4
    assert (
        "the number of ground actions before pruning (with 16,777,216 of 'robot_navigation')"
        in str(e)
    )
    assert "ROSPOMDP_MAX_GROUND_ACTIONS=" in str(e)


def test_bad_limit_variable_is_a_model_error(ours: Folder, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("ROSPOMDP_MAX_DEPTH", "lots")
    with pytest.raises(ModelError, match="ROSPOMDP_MAX_DEPTH='lots' is not an integer"):
        read_plp_folder(ours.path)
