"""The code generator package: its cache key covers every file of it, and the numba
decorator options are parameters of the function builder."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from rospomdp.compile.codegen import version
from rospomdp.compile.codegen.module import FASTMATH, njit_function

PACKAGE = Path(version.__file__).parent


def test_every_package_file_is_hashed() -> None:
    names = {p.name for p in version.hashed_sources() if p.parent == PACKAGE}
    assert names == {p.name for p in PACKAGE.glob("*.py")}
    assert {"lower.py", "rng.py", "api.py", "bits.py"} <= {p.name for p in version.hashed_sources()}


@pytest.mark.parametrize("name", sorted(p.name for p in PACKAGE.glob("*.py")))
def test_editing_any_package_file_changes_the_generator_hash(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A copy of compile/ (and model/) whose ``name`` gets one more comment line hashes
    differently."""
    ignore = shutil.ignore_patterns("*.pyc", "__pycache__")
    shutil.copytree(PACKAGE.parent, tmp_path / "compile", ignore=ignore)
    shutil.copytree(PACKAGE.parent.parent / "model", tmp_path / "model", ignore=ignore)
    copy = tmp_path / "compile" / "codegen"
    monkeypatch.setattr(version, "_PACKAGE", copy)
    before = version.generator_hash.__wrapped__()
    with (copy / name).open("a") as f:
        f.write("# edited\n")
    assert version.generator_hash.__wrapped__() != before


@pytest.mark.parametrize("name", version._MODEL_SOURCES)
def test_editing_the_model_expression_sources_changes_the_generator_hash(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The compiler folds and rewrites with model/'s toolkit, so those files are in the key."""
    ignore = shutil.ignore_patterns("*.pyc", "__pycache__")
    shutil.copytree(PACKAGE.parent, tmp_path / "compile", ignore=ignore)
    shutil.copytree(PACKAGE.parent.parent / "model", tmp_path / "model", ignore=ignore)
    monkeypatch.setattr(version, "_PACKAGE", tmp_path / "compile" / "codegen")
    before = version.generator_hash.__wrapped__()
    with (tmp_path / "model" / name).open("a") as f:
        f.write("# edited\n")
    assert version.generator_hash.__wrapped__() != before


def test_decorator_options_are_parameters() -> None:
    body = "    return 0\n"
    assert njit_function("f", "x", body).startswith("@njit(cache=True)\ndef f(x):\n")
    text = njit_function("step", "s", body, sig="STEP_SIG", fastmath=FASTMATH, nrt=False)
    assert text.splitlines()[0] == (
        "@njit(STEP_SIG, fastmath={'reassoc', 'nsz'}, cache=True, _nrt=False)"
    )


def test_warm_shared_compiles_every_helper_generated_code_calls() -> None:
    from rospomdp.compile import warm_shared
    from rospomdp.compile.bits import select
    from rospomdp.compile.rng import out_at, rand01

    assert warm_shared() >= 10
    assert rand01.signatures and out_at.signatures and len(select.signatures) >= 3
