"""The Python block of examples/armadillo/ros/README.md runs as written: real rosmaster, the
robot node, the dispatcher under the system Python, and the planner loop to the goal."""

from __future__ import annotations

import contextlib
import io
import re
import shutil
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

README = Path(__file__).resolve().parents[2] / "examples" / "armadillo" / "ros" / "README.md"


def test_ros_readme_python_block_runs(tmp_path, monkeypatch):
    pytest.importorskip("rosgraph")
    if shutil.which("rosmaster") is None:
        pytest.skip("rosmaster not installed")
    monkeypatch.setenv("ROSPOMDP_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("ROS_HOME", str(tmp_path / "ros"))
    text = README.read_text()
    assert "being wired" not in text
    (block,) = re.findall(r"^```python\n(.*?)^```", text, re.S | re.M)
    out = io.StringIO()
    ns: dict[str, object] = {}
    with contextlib.redirect_stdout(out):
        exec(compile(block, str(README), "exec"), ns)
    assert ns["result"].reached_goal, out.getvalue()  # type: ignore[attr-defined]
