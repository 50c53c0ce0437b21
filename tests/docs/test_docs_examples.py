"""The Python code blocks of docs/api.md and docs/gym.md run, in order, as one program per
page (what a reader who copies them gets), with a private compile cache."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[2] / "docs"
PAGES = ["api.md", "gym.md"]


def python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, re.S | re.M)


@pytest.mark.parametrize("page", PAGES)
def test_page_examples_run(page, tmp_path, monkeypatch):
    monkeypatch.setenv("ROSPOMDP_CACHE", str(tmp_path / "cache"))
    blocks = python_blocks((DOCS / page).read_text())
    assert len(blocks) >= 2
    namespace: dict[str, object] = {"__name__": f"docs_{page}"}
    out = io.StringIO()
    for i, code in enumerate(blocks, 1):
        with contextlib.redirect_stdout(out):
            exec(compile(code, f"{page}:block{i}", "exec"), namespace)
    printed = out.getvalue()
    assert "s[0]" not in printed and "nan" not in printed.split()


def test_api_ten_lines_and_what_they_show(tmp_path, monkeypatch):
    """The first example plans ARMadillo in at most ten lines after its imports, reaches the
    goal in world 2, and the summaries print by fluent name."""
    monkeypatch.setenv("ROSPOMDP_CACHE", str(tmp_path / "cache"))
    blocks = python_blocks((DOCS / "api.md").read_text())
    code = [ln for ln in blocks[0].splitlines() if ln.strip()]
    body = [ln for ln in code if not ln.startswith(("from ", "import ", "print("))]
    assert len(body) <= 10, body
    ns: dict[str, object] = {}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(blocks[0], ns)
    assert "goal reached: True" in out.getvalue() and "P(goal) = 1.0" in out.getvalue()
    gp = ns["belief"].goal_probability()  # type: ignore[attr-defined]
    assert isinstance(gp, float) and gp == 1.0
    assert repr(ns["info"]).startswith("PlanInfo(") and "nan" not in repr(ns["info"])
    assert len(repr(ns["info"])) < 400
    with contextlib.redirect_stdout(out):
        for block in blocks[1:4]:  # models, compiled model, beliefs
            exec(block, ns)
    assert "'object_at(can,corridor)': " in out.getvalue()  # the table is by name


def test_docs_link_only_to_files_in_the_repository():
    """Every relative link and backticked repository path in the top-level docs exists
    (``path::test`` names a test in a file)."""
    root = DOCS.parent
    pages = [
        root / "README.md",
        *DOCS.glob("*.md"),
        *root.glob("examples/**/README.md"),
    ]
    missing = []
    for page in pages:
        text = page.read_text()
        for target in re.findall(r"\]\(([^)#\s]+)[^)]*\)", text):
            if "://" in target:
                continue
            if not (page.parent / target).exists():
                missing.append(f"{page.relative_to(root)}: {target}")
        for target in re.findall(
            r"`((?:src|tests|docs|examples|benchmarks|scripts)/[^`\s*]+)`", text
        ):
            if not (root / target.split("::")[0]).exists():
                missing.append(f"{page.relative_to(root)}: {target}")
        if "shared folder" in text or "shared/notes" in text:
            missing.append(f"{page.relative_to(root)}: a pointer outside the repository")
    for path in POINTER_FREE_CODE:
        if "shared/notes" in (root / path).read_text():
            missing.append(f"{path}: a pointer outside the repository")
    assert not missing, missing


#: source files whose comments were fixed to point only inside the repository
POINTER_FREE_CODE = ["src/rospomdp/compile/rng.py"]
