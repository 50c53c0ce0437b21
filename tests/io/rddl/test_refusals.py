"""Every construct the reader refuses names the file, the line and the construct's text."""

from __future__ import annotations

from pathlib import Path

import pytest

from rospomdp.errors import ModelError
from rospomdp.io.rddl import read_rddl
from tests.io.rddl.helpers import DOMAIN, INSTANCE, write


def _line_of(text: str, needle: str) -> int:
    for i, line in enumerate(text.splitlines(), 1):
        if needle in line:
            return i
    raise AssertionError(needle)


def _refused(
    tmp_path: Path,
    domain: str,
    needle: str,
    match: str,
    instance: str = INSTANCE,
    in_instance: bool = False,
    **opts: object,
) -> ModelError:
    folder = write(tmp_path / "m", domain, instance)
    with pytest.raises(ModelError, match=match) as ei:
        read_rddl(folder, **opts)
    err = ei.value
    assert err.src is not None
    want_file = "instance.rddl" if in_instance else "domain.rddl"
    assert Path(err.src.file).name == want_file, err
    assert err.src.line == _line_of(instance if in_instance else domain, needle), err
    assert needle.split("(")[0] in err.src.construct, err
    return err


CASES = [
    # (what is replaced, by what, the text to find on the error's line, message regex)
    (
        "open'(?b) = if (poke(?b)) then Bernoulli(P) else open(?b);",
        "open'(?b) = if (poke(?b)) then Poisson(P) > 0 else open(?b);",
        "Poisson(P)",
        "distribution 'Poisson' is not supported",
    ),
    (
        "seen(?b) = open'(?b) ^ Bernoulli(0.9);",
        "seen(?b) = open'(?b) ^ (cos[P] > 0);",
        "cos[P]",
        "function 'cos' is not supported",
    ),
    (
        "reward = (sum_{?b : box} [open(?b)])",
        "reward = (avg_{?b : box} [open(?b)])",
        "avg_{?b : box}",
        "aggregation 'avg'",
    ),
    (
        "lvl : { state-fluent, grade, default = @low };",
        "lvl : { state-fluent, real, default = 0.0 };",
        "lvl : { state-fluent, real",
        "real-valued state-fluent 'lvl' is not supported",
    ),
    (
        "poke(box) : { action-fluent, bool, default = false };",
        "poke(box) : { action-fluent, int, default = 0 };",
        "poke(box) : { action-fluent, int",
        "only bool action fluents",
    ),
    (
        "box : object;",
        "thing : object;\n    box : thing;",
        "box : thing;",
        "subtype of 'thing'|RDDL syntax error",
    ),
]


@pytest.mark.parametrize(
    ("old", "new", "needle", "match"),
    CASES,
    ids=["Poisson", "cos", "avg", "real-state", "int-action", "subtype"],
)
def test_refused_construct(tmp_path: Path, old: str, new: str, needle: str, match: str) -> None:
    assert old in DOMAIN
    domain = DOMAIN.replace(old, new)
    if "lvl : { state-fluent, real" in needle:
        domain = domain.replace("then @high else lvl", "then 1.0 else lvl")
    if "int" in new and "action" in new:
        domain = domain.replace("poke(?b) =>", "(poke(?b) > 0) =>")
    _refused(tmp_path, domain, needle, match)


def test_switch_on_random_value_refused(tmp_path: Path) -> None:
    domain = DOMAIN.replace(
        "lvl' = if (exists_{?b : box} [open'(?b)]) then @high else lvl;",
        "lvl' = switch (Discrete(grade, @low : 0.5, @high : 0.5)) "
        "{ case @low : @high, default : lvl };",
    )
    _refused(tmp_path, domain, "switch (Discrete", "switch over a random expression")


def test_python_function_refused(tmp_path: Path) -> None:
    domain = DOMAIN.replace("Bernoulli(P)", "Bernoulli($f[P])")
    _refused(tmp_path, domain, "$f[P]", r"external Python functions")


def test_syntax_error_points_at_its_line(tmp_path: Path) -> None:
    domain = DOMAIN.replace(
        "seen(?b) = open'(?b) ^ Bernoulli(0.9);", "seen(?b) = open'(?b) ^^ Bernoulli(0.9);"
    )
    _refused(tmp_path, domain, "^^", "RDDL syntax error")


def test_syntax_error_in_instance_points_at_instance(tmp_path: Path) -> None:
    inst = INSTANCE.replace("horizon = 20;", "horizon = = 20;")
    _refused(
        tmp_path, DOMAIN, "horizon = = 20;", "RDDL syntax error", instance=inst, in_instance=True
    )


def test_undefined_fluent_named_with_line(tmp_path: Path) -> None:
    domain = DOMAIN.replace("else open(?b);", "else opened(?b);")
    err = _refused(tmp_path, domain, "opened(?b)", "opened")
    assert "opened" in str(err)


def test_concurrency_refused_on_request(tmp_path: Path) -> None:
    inst = INSTANCE.replace("max-nondef-actions = 1;", "max-nondef-actions = 2;")
    _refused(
        tmp_path,
        DOMAIN,
        "max-nondef-actions = 2;",
        "concurrent actions are not supported",
        instance=inst,
        in_instance=True,
        concurrency="refuse",
    )


def test_concurrency_accepted_with_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    inst = INSTANCE.replace("max-nondef-actions = 1;", "max-nondef-actions = 2;")
    m = read_rddl(write(tmp_path / "m", DOMAIN, inst))
    assert "poke" in m.actions
    assert any("one action per step" in r.message for r in caplog.records)


def test_violated_nonfluent_constraint(tmp_path: Path) -> None:
    domain = DOMAIN.replace(
        "  action-preconditions {",
        "  state-action-constraints {\n    P <= 0.5;\n  };\n  action-preconditions {",
    )
    _refused(tmp_path, domain, "state-action-constraints", "violates the constraint")


def test_unknown_pragma_did_you_mean(tmp_path: Path) -> None:
    inst = INSTANCE + "//@ invalid-penalti = -3;\n"
    err = _refused(
        tmp_path, DOMAIN, "invalid-penalti", "unknown pragma", instance=inst, in_instance=True
    )
    assert "did you mean 'invalid-penalty'" in str(err)


def test_pragma_with_unknown_fluent(tmp_path: Path) -> None:
    inst = INSTANCE + "//@ bernoulli 0.5 : opn(b1);\n"
    err = _refused(
        tmp_path, DOMAIN, "opn(b1)", "not a state fluent", instance=inst, in_instance=True
    )
    assert "did you mean 'open'" in str(err)


def test_non_utf8_file_is_read(tmp_path: Path) -> None:
    folder = tmp_path / "latin"
    folder.mkdir()
    data = DOMAIN.replace("domain tiny {", "// auteur : J\xe9r\xf4me, caf\xe9\ndomain tiny {")
    (folder / "domain.rddl").write_bytes(data.encode("latin-1"))
    (folder / "instance.rddl").write_bytes(INSTANCE.encode("latin-1"))
    with pytest.raises(UnicodeDecodeError):
        (folder / "domain.rddl").read_text(encoding="utf-8")
    m = read_rddl(folder)
    assert "poke" in m.actions
    # an error in such a file still names its line
    bad = data.replace("Bernoulli(0.9)", "Poisson(0.9)")
    (folder / "domain.rddl").write_bytes(bad.encode("latin-1"))
    with pytest.raises(ModelError) as ei:
        read_rddl(folder)
    assert ei.value.src is not None
    assert ei.value.src.line == _line_of(bad, "Poisson(0.9)")
