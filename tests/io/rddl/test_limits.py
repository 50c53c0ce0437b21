"""Bounded model input: nesting and grounded sizes are refused before the work, with the file,
the line, the size the model would reach and the variable that raises the limit."""

from __future__ import annotations

from pathlib import Path

import pytest

from rospomdp.errors import ModelError
from rospomdp.io.rddl import read_rddl
from rospomdp.model.limits import Limits
from tests.io.rddl.helpers import DOMAIN, INSTANCE, write


def _chain(n: int) -> str:
    return "".join(f"if (open(b1) ^ poke(b2)) then {i} else " for i in range(n)) + "0"


def test_rddl_deep_expression_refused_at_its_line(tmp_path: Path):
    domain = DOMAIN.replace("  reward = ", "  reward = " + _chain(2000) + " + ")
    folder = write(tmp_path / "m", domain)
    with pytest.raises(ModelError) as info:
        read_rddl(folder)  # today: RecursionError
    e = info.value
    line = next(i for i, s in enumerate(domain.splitlines(), 1) if "reward =" in s)
    assert e.src is not None and e.src.file.endswith("domain.rddl") and e.src.line == line
    assert "the nesting depth of the reward would reach 2,00" in str(e)
    assert "ROSPOMDP_MAX_DEPTH=" in str(e)


def test_rddl_depth_over_limit_after_lowering_is_refused(tmp_path: Path):
    """300 nested ifs pass pyRDDLGym but would not compile (Python nests at most 200 parens)."""
    domain = DOMAIN.replace("  reward = ", "  reward = " + _chain(300) + " + ")
    with pytest.raises(ModelError, match="nesting depth of the reward would reach 30"):
        read_rddl(write(tmp_path / "m", domain))


def test_rddl_huge_grounding_refused_before_pyrddlgym_grounds_it(tmp_path: Path):
    domain = DOMAIN.replace(
        "    seen(box)",
        "    big(box, box, box) : { state-fluent, bool, default = false };\n    seen(box)",
    ).replace("  cpfs {", "  cpfs {\n    big'(?a, ?b, ?c) = big(?a, ?b, ?c);")
    objs = ", ".join(f"x{i}" for i in range(80))
    instance = INSTANCE.replace("box : {b1, b2, b3}", "box : {b1, b2, b3, " + objs + "}")
    with pytest.raises(ModelError) as info:
        read_rddl(write(tmp_path / "m", domain, instance))
    e = info.value
    assert e.src is not None and e.src.file.endswith("domain.rddl")
    assert "big(box, box, box)" in e.src.construct
    assert "ground state-fluents (with 571,787 of 'big') would reach" in str(e)
    assert "ROSPOMDP_MAX_GROUND_FLUENTS=" in str(e)
    read_rddl(write(tmp_path / "m", domain, instance), limits=Limits(max_ground_fluents=10**6))


def test_rddl_many_ground_actions_refused(tmp_path: Path):
    domain = DOMAIN.replace(
        "    poke(box)",
        "    hit(box, box) : { action-fluent, bool, default = false };\n    poke(box)",
    )
    with pytest.raises(
        ModelError, match=r"ground actions \(with 9 of 'hit'\) would reach 9, above the limit of 8"
    ):
        read_rddl(write(tmp_path / "m", domain), limits=Limits(max_ground_actions=8))


def test_rddl_huge_nonfluent_refused(tmp_path: Path):
    """A constant table is a tensor in pyRDDLGym: 80^4 entries would be allocated at once."""
    domain = DOMAIN.replace(
        "    P : {", "    W(box, box, box, box) : { non-fluent, real, default = 0.0 };\n    P : {"
    )
    objs = ", ".join(f"x{i}" for i in range(80))
    instance = INSTANCE.replace("box : {b1, b2, b3}", "box : {b1, b2, b3, " + objs + "}")
    with pytest.raises(ModelError, match="ground non-fluents \\(with 47,458,321 of 'W'\\)"):
        read_rddl(write(tmp_path / "m", domain, instance))
