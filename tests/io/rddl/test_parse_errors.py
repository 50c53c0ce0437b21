"""Every pyRDDLGym parse or compile failure is one ModelError line with file:line and a hint;
undefined names get "did you mean"; an instance without a non-fluents block is read."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from rospomdp.errors import ModelError
from rospomdp.io.rddl import read_rddl
from tests.io.rddl.helpers import DOMAIN, INSTANCE, write

NO_NONFLUENTS = """instance tiny_inst {
  domain = tiny;
  objects { box : {b1, b2, b3}; };
  init-state { open(b2) = true; };
  max-nondef-actions = 1;
  horizon = 20;
  discount = 0.9;
}
"""


def _line(text: str, needle: str) -> int:
    return next(i for i, s in enumerate(text.splitlines(), 1) if needle in s)


def _error(tmp_path: Path, domain: str = DOMAIN, instance: str = INSTANCE) -> ModelError:
    with pytest.raises(ModelError) as info:
        read_rddl(write(tmp_path / "m", domain, instance))
    e = info.value
    assert e.src is not None and e.src.line is not None, str(e)
    assert e.hint, str(e)
    assert "\n" not in str(e)
    return e


def test_instance_without_nonfluents_block_is_read(tmp_path: Path):
    """Today: internal error KeyError 'non_fluents'. Objects come from the instance."""
    model = read_rddl(write(tmp_path / "m", DOMAIN, NO_NONFLUENTS))
    assert model.types["box"].objects == ("b1", "b2", "b3")
    assert model.fluents["P"].default == 0.3 and not model.nonfluent_values
    assert [a.name for a in model.grounding.actions] == ["poke(b1)", "poke(b2)", "poke(b3)", "noop"]


def test_instance_without_objects_or_nonfluents_is_read(tmp_path: Path):
    domain = """domain coin {
  pvariables {
    heads : { state-fluent, bool, default = false };
    flip : { action-fluent, bool, default = false };
    saw : { observ-fluent, bool };
  };
  cpfs {
    heads' = if (flip) then Bernoulli(0.5) else heads;
    saw = heads';
  };
  reward = heads;
}
"""
    instance = "instance coin1 {\n  domain = coin;\n  horizon = 5;\n  discount = 1.0;\n}\n"
    model = read_rddl(write(tmp_path / "m", domain, instance))
    assert set(model.actions) == {"flip", "noop"}


def test_undefined_name_gets_did_you_mean(tmp_path: Path):
    domain = DOMAIN.replace("    open'(?b) = if (poke(?b))", "    open'(?b) = if (pokee(?b))")
    e = _error(tmp_path, domain)
    assert "undefined variable 'pokee'" in str(e) and e.hint == "did you mean 'poke'?"
    assert e.src is not None and e.src.line == _line(domain, "pokee(")


def test_undefined_object_gets_did_you_mean(tmp_path: Path):
    instance = INSTANCE.replace(
        "init-state { open(b2) = true; };", "init-state { open(bx2) = true; };"
    )
    e = _error(tmp_path, DOMAIN, instance)
    assert e.src is not None and e.src.file.endswith("instance.rddl")
    assert e.src.line == _line(instance, "bx2") and e.hint == "did you mean 'b2'?"


@pytest.mark.parametrize(
    ("old", "new", "hint"),
    [
        ("observ-fluent", "obsrv-fluent", "did you mean 'observ-fluent'?"),
        ("horizon = 20", "horizn = 20", "did you mean 'horizon'?"),
        ("default = false };\n    lvl", "default = fals };\n    lvl", "did you mean 'false'?"),
        ("poke(?b) => ~open(?b)", "poke(?b) => ~open(?b) objects", "is an RDDL keyword"),
        ("Bernoulli(P)", "Bernoulli(P", "close it"),
        ("Bernoulli(0.9)", "Bernoulli(0.9) # 2", "remove it"),
    ],
)
def test_parser_errors_have_line_and_hint(tmp_path: Path, old: str, new: str, hint: str):
    in_instance = old in INSTANCE
    domain = DOMAIN if in_instance else DOMAIN.replace(old, new, 1)
    instance = INSTANCE.replace(old, new, 1) if in_instance else INSTANCE
    assert domain != DOMAIN or instance != INSTANCE
    e = _error(tmp_path, domain, instance)
    assert hint in (e.hint or ""), str(e)
    text = instance if in_instance else domain
    assert e.src is not None and e.src.file.endswith(
        "instance.rddl" if in_instance else "domain.rddl"
    )
    assert e.src.line == _line(text, new.split("\n")[0]), str(e)


def test_random_damage_never_escapes_as_another_exception(tmp_path: Path):
    """Seeded deletions, insertions and truncations of the tiny model: each either reads or
    raises one ModelError line with a line number — never an internal error."""
    rng = random.Random(7)
    tokens = ["(", ")", "{", "}", ";", "=", "if", "then", "~", "^", "'", "?b", "box", "[", ":"]
    tokens += ["Bernoulli", "@x", "$y", "non-fluents", "instance", "domain", "objects", "1.5"]
    for i in range(40):
        in_domain = rng.random() < 0.7
        text = DOMAIN if in_domain else INSTANCE
        pos = rng.randrange(len(text))
        kind = rng.randrange(3)
        if kind == 0:
            text = text[:pos] + text[pos + rng.randint(1, 5) :]
        elif kind == 1:
            text = text[:pos] + " " + rng.choice(tokens) + " " + text[pos:]
        else:
            text = text[:pos]
        folder = write(
            tmp_path / f"m{i}", text if in_domain else DOMAIN, INSTANCE if in_domain else text
        )
        try:
            read_rddl(folder)
        except ModelError as e:
            assert e.src is not None and "\n" not in str(e), str(e)
