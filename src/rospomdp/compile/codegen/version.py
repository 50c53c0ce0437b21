"""The generator's identity, part of every compiled model's cache key: a version number and a
hash of every source file the generated code's meaning depends on, so editing any of them
invalidates cached models (numba stamps a cache entry with its own file only and does not
notice changes in the files it inlines from)."""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

#: Bump when the generated code's meaning changes without a source change here (the hashes
#: of the sources below are mixed in as well).
GENERATOR_VERSION = "3"  # 2: sparse iteration of constant-guarded aggregates; 3: fast draws

_PACKAGE = Path(__file__).parent
#: the compile/ modules the generated code imports or the generator uses, besides this package
_COMPILE_SOURCES = ("lower.py", "rng.py", "api.py", "bits.py")
#: the model/ modules the generator folds, rewrites and walks expressions with
_MODEL_SOURCES = ("expr.py", "rewrite.py", "simplify.py")


def hashed_sources() -> list[Path]:
    """Every ``.py`` file of this package, then the other compile/ and model/ sources it
    depends on (fixed order)."""
    model = _PACKAGE.parent.parent / "model"
    return (
        sorted(_PACKAGE.glob("*.py"))
        + [_PACKAGE.parent / n for n in _COMPILE_SOURCES]
        + [model / n for n in _MODEL_SOURCES]
    )


@functools.cache
def generator_hash() -> str:
    """A hash of the code generator's own sources and numba's version (part of every cache
    key; computed once per process)."""
    import numba

    h = hashlib.sha256(GENERATOR_VERSION.encode())
    for path in hashed_sources():
        h.update(path.name.encode())
        h.update(path.read_bytes())
    h.update(numba.__version__.encode())
    return h.hexdigest()[:16]
