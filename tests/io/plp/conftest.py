"""Shared paths and a helper that writes edited copies of a model folder into tmp_path."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.reference import REF

ROOT = Path(__file__).resolve().parents[3]
EXAMPLES = REF / "ROS-POMDP-Examples/examples/PLPs with Environment file"
ICAPS = EXAMPLES / "ICAPS experiment PLPs (for Java Simulator creation)"
TOY = EXAMPLES / "PLPs with environment file (for RDDL creation)"
PLP_2016 = REF / "PLP-repo/Examples"
OURS = ROOT / "examples/armadillo"

needs_reference = pytest.mark.skipif(not REF.is_dir(), reason="reference PLP files not present")


class Folder:
    """A copy of a model folder in which files can be edited; ``line_of`` finds a text's line."""

    def __init__(self, src: Path, dst: Path):
        shutil.copytree(src, dst)
        self.path = dst

    def edit(self, name: str, old: str, new: str, count: int = 1) -> int:
        """Replace ``old`` by ``new`` in file ``name``; return the line where ``new`` starts."""
        f = self.path / name
        text = f.read_text()
        assert old in text, f"{old!r} not in {name}"
        text = text.replace(old, new, count)
        f.write_text(text)
        return text[: text.index(new)].count("\n") + 1

    def write(self, name: str, text: str) -> Path:
        f = self.path / name
        f.write_text(text)
        return f

    def file(self, name: str) -> str:
        return str(self.path / name)


@pytest.fixture
def ours(tmp_path: Path) -> Folder:
    """An editable copy of examples/armadillo."""
    return Folder(OURS, tmp_path / "armadillo")
