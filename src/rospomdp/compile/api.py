"""The contract between the compiler and everything that runs a compiled model.

A compiled model is three numba functions with fixed signatures, handed to solvers and belief
updaters as first-class function values (``types.FunctionType``), so one cached search kernel
serves every model (numba's disk cache keeps such a kernel across processes; a dispatcher
passed as a plain argument or closed over recompiles in every process):

* ``step(s, a, out, rng) -> (obs, reward, done)``: writes the next state of ``s`` under ground
  action ``a`` into ``out`` (never aliasing ``s``); ``obs`` is the observation id (``-1`` =
  invalid action: then ``out == s`` and ``reward`` is the model's invalid penalty).
* ``legal(s, a) -> bool``: whether ``a``'s precondition holds in ``s``.
* ``init(out, rng)``: samples an initial state from the initial belief into ``out``.

States are ``int64[::1]`` of length ``state_size`` in ``Grounding.state`` order; ``rng`` is a
``uint64[::1]`` stream from ``rng.seed_stream``. ``INVALID_OBS`` (the model's invalid
observation id) is re-exported here for compiled-code users.
"""

from __future__ import annotations

import os
import sys

from numba import types

from rospomdp.model.ground import INVALID_OBS


def _numba_np_without_blas_check() -> None:
    """Import numba's NumPy implementations (``numba.np.arraymath``) with ``scipy.linalg``
    hidden. That module checks at import whether ``scipy.linalg.cython_blas`` loads, only to
    choose how compiled ``np.correlate``/``np.convolve`` take inner products of floats (BLAS or
    a loop); importing ``scipy.linalg`` costs 0.3 s of CPU, a fifth of a warm first decision,
    in every process that loads a numba function. Nothing of rospomdp's calls those two, and
    ``np.dot``, ``np.linalg`` and the rest still find BLAS: they import ``scipy.linalg`` when
    they are compiled. Done once, here, because every module of rospomdp that compiles or loads
    numba code imports this one first; nothing is hidden when ``scipy.linalg`` or numba's
    module is already loaded (or ``ROSPOMDP_NUMBA_BLAS_CHECK=1``)."""
    if (
        "numba.np.arraymath" in sys.modules
        or "scipy.linalg" in sys.modules
        or os.environ.get("ROSPOMDP_NUMBA_BLAS_CHECK") == "1"
    ):
        return
    sys.modules["scipy.linalg"] = None  # type: ignore[assignment]  # import fails at once
    try:
        import numba.np.arraymath  # noqa: F401
    except ImportError:  # a numba that insists: its CPU target imports it again, unhidden
        pass
    finally:
        if "scipy.linalg" in sys.modules and sys.modules["scipy.linalg"] is None:
            del sys.modules["scipy.linalg"]


_numba_np_without_blas_check()

STATE = types.Array(types.int64, 1, "C")
#: states as rows (particle sets, batches of states)
STATES = types.Array(types.int64, 2, "C")
RNG = types.Array(types.uint64, 1, "C")
STEP_SIG = types.Tuple((types.int64, types.float64, types.boolean))(STATE, types.int64, STATE, RNG)
LEGAL_SIG = types.boolean(STATE, types.int64)
INIT_SIG = types.void(STATE, RNG)
STEP_FT = types.FunctionType(STEP_SIG)
LEGAL_FT = types.FunctionType(LEGAL_SIG)
INIT_FT = types.FunctionType(INIT_SIG)

__all__ = [
    "INIT_FT",
    "INIT_SIG",
    "INVALID_OBS",
    "LEGAL_FT",
    "LEGAL_SIG",
    "RNG",
    "STATE",
    "STATES",
    "STEP_FT",
    "STEP_SIG",
]
