"""``rospomdp.compile.api`` loads numba's NumPy implementations without numba's BLAS check
(which imports ``scipy.linalg``), and numba's linear algebra still works after it."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytest.importorskip("scipy")

PROBE = """
import json, sys
import numpy as np
import rospomdp.compile.api
from numba import njit
njit(lambda: 1)()  # numba's CPU target starts here
hidden = "scipy.linalg" not in sys.modules
@njit
def dot(a, b):
    return np.dot(a, b)
a, b = np.arange(4.0), np.arange(4.0) + 1.0
ok = float(dot(a, b)) == float(a @ b)
import scipy.linalg
print(json.dumps({"hidden": hidden, "dot": ok, "linalg": scipy.linalg.norm(a) > 0}))
"""


def probe(**env: str) -> dict[str, bool]:
    r = subprocess.run(
        [sys.executable, "-c", PROBE],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    return json.loads(r.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def test_blas_check_is_skipped_and_linear_algebra_still_works() -> None:
    assert probe() == {"hidden": True, "dot": True, "linalg": True}


def test_the_check_runs_when_asked() -> None:
    assert probe(ROSPOMDP_NUMBA_BLAS_CHECK="1") == {"hidden": False, "dot": True, "linalg": True}
