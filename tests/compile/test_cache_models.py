"""The read-model cache: a second read of unchanged RDDL files comes from the cache (the same
model), any change of the files, the options or rospomdp's code reads them again, and a file
with an error is always read, so it is reported with its file and line."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import pytest

from rospomdp.compile import cache
from rospomdp.errors import ModelError
from rospomdp.io.loader import load_model, rddl_key_parts
from tests.io.rddl.helpers import DOMAIN, INSTANCE

HIT = "from the cache"


@pytest.fixture
def model_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(cache.ENV_VAR, str(tmp_path / "cache"))
    d = tmp_path / "tiny"
    d.mkdir()
    (d / "domain.rddl").write_text(DOMAIN)
    (d / "instance.rddl").write_text(INSTANCE)
    return d


def load(path: Path, caplog: pytest.LogCaptureFixture, **options: object) -> tuple[object, bool]:
    """The model and whether it came from the cache."""
    caplog.clear()
    with caplog.at_level(logging.DEBUG, logger="rospomdp.compile.cache"):
        m = load_model(path, **options)
    return m, any(HIT in r.getMessage() for r in caplog.records)


def stored(tmp_path: Path) -> int:
    return len(list((tmp_path / "cache" / cache.MODELS).glob("*.pickle")))


def test_a_second_read_comes_from_the_cache(
    model_dir: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    first, hit = load(model_dir, caplog)
    assert not hit and stored(tmp_path) == 1
    second, hit = load(model_dir, caplog)
    assert hit
    assert second == first and second.content_hash == first.content_hash  # type: ignore[attr-defined]
    assert "grounding" in vars(second)  # stored grounded: a warm run does not ground again
    assert second.grounding.state.size == first.grounding.state.size  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", ["domain.rddl", "instance.rddl"])
def test_editing_a_file_reads_it_again(
    name: str, model_dir: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    load(model_dir, caplog)
    f = model_dir / name
    f.write_text(f.read_text().replace("horizon = 20", "horizon = 25") + "\n// edited\n")
    m, hit = load(model_dir, caplog)
    assert not hit and stored(tmp_path) == 2
    assert m.horizon == (25 if name == "instance.rddl" else 20)  # type: ignore[attr-defined]


def test_options_are_part_of_the_key(model_dir: Path, caplog: pytest.LogCaptureFixture) -> None:
    load(model_dir, caplog)
    m, hit = load(model_dir, caplog, invalid_penalty=-7.0)
    assert not hit and m.invalid_penalty == -7.0  # type: ignore[attr-defined]
    _, hit = load(model_dir, caplog, invalid_penalty=-7.0)
    assert hit


def test_an_initial_state_folder_is_part_of_the_key(model_dir: Path) -> None:
    before = rddl_key_parts(model_dir, {})
    (model_dir / "initial").mkdir()
    (model_dir / "initial" / "init.rddl").write_text("// one\n")
    with_init = rddl_key_parts(model_dir, {})
    (model_dir / "initial" / "init.rddl").write_text("// two\n")
    assert len({repr(before), repr(with_init), repr(rddl_key_parts(model_dir, {}))}) == 3
    init = str((model_dir / "initial" / "init.rddl").resolve())
    assert init in rddl_key_parts(model_dir, {})
    assert init not in rddl_key_parts(model_dir, {"initial_state": False})


def test_editing_any_source_file_changes_the_code_hash(tmp_path: Path) -> None:
    pkg = Path(cache.__file__).resolve().parent.parent
    copy = tmp_path / "rospomdp"
    shutil.copytree(pkg, copy, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    before = cache.package_hash.__wrapped__(copy)
    for rel in ("io/rddl/reader.py", "model/simplify.py", "io/rddl/lower.py"):
        with (copy / rel).open("a") as f:
            f.write("# edited\n")
        after = cache.package_hash.__wrapped__(copy)
        assert after != before
        before = after


def test_other_code_reads_the_files_again(
    model_dir: Path, caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    load(model_dir, caplog)
    monkeypatch.setattr(cache, "package_hash", lambda: "another revision")
    _, hit = load(model_dir, caplog)
    assert not hit


def test_a_file_with_an_error_is_reported_with_its_line(
    model_dir: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    load(model_dir, caplog)  # cached while it reads cleanly
    dom = model_dir / "domain.rddl"
    dom.write_text(dom.read_text().replace("default = 0.3 };", "default = 0.3 ;"))
    for _ in range(2):  # and nothing is stored for the broken file
        with pytest.raises(ModelError) as ei:
            load_model(model_dir)
        assert str(dom) in str(ei.value) and ei.value.src and ei.value.src.line
    assert stored(tmp_path) == 1


def test_the_readers_warnings_are_logged_on_a_hit(
    model_dir: Path, caplog: pytest.LogCaptureFixture
) -> None:
    inst = model_dir / "instance.rddl"
    inst.write_text(inst.read_text().replace("max-nondef-actions = 1", "max-nondef-actions = 2"))
    for expect_hit in (False, True):
        _, hit = load(model_dir, caplog)
        assert hit == expect_hit
        warned = [r for r in caplog.records if r.levelno == logging.WARNING]
        assert any("max-nondef-actions = 2" in r.getMessage() for r in warned)


def test_an_unreadable_entry_is_read_again(
    model_dir: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    first, _ = load(model_dir, caplog)
    (entry,) = (tmp_path / "cache" / cache.MODELS).glob("*.pickle")
    entry.write_bytes(entry.read_bytes()[:100])
    m, hit = load(model_dir, caplog)
    assert not hit and m == first
    _, hit = load(model_dir, caplog)
    assert hit


def test_prune_keeps_the_recent_models(model_dir: Path, tmp_path: Path) -> None:
    load_model(model_dir)
    load_model(model_dir, invalid_penalty=-3.0)
    assert stored(tmp_path) == 2
    assert cache.prune_cache(keep=1) >= 1
    assert stored(tmp_path) == 1


def test_an_unusable_cache_folder_only_costs_the_cache(
    model_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    monkeypatch.setenv(cache.ENV_VAR, str(blocker / "cache"))
    assert load_model(model_dir).horizon == 20  # type: ignore[attr-defined]
