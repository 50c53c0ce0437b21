"""Make the hand-written toy models of tests/solvers importable here."""

import sys
from pathlib import Path

_TOYS = str(Path(__file__).resolve().parents[1] / "solvers")
if _TOYS not in sys.path:
    sys.path.insert(0, _TOYS)
