"""Disk cache of generated model modules, in the one form numba's cache hits across processes.

A module is a content-named ``.py`` file, written once and atomically, imported under its own
name registered in ``sys.modules`` before numba compiles it (pitfall b), so numba's
``cache=True`` files next to it load in later processes.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import sys
import tempfile
from pathlib import Path
from types import ModuleType

from rospomdp.errors import RospomdpError

log = logging.getLogger(__name__)

ENV_VAR = "ROSPOMDP_CACHE"


def cache_root(cache_dir: str | os.PathLike[str] | None = None) -> Path:
    """The cache directory: the argument, else ``$ROSPOMDP_CACHE``, else
    ``~/.cache/rospomdp/compiled`` (always absolute; numba.md pitfall d)."""
    if cache_dir is None:
        cache_dir = os.environ.get(ENV_VAR) or Path.home() / ".cache" / "rospomdp" / "compiled"
    p = Path(cache_dir).expanduser().absolute()
    try:
        p.mkdir(parents=True, exist_ok=True)
        if not os.access(p, os.W_OK):
            raise PermissionError(f"not writable: {p}")
    except OSError as ex:
        raise RospomdpError(
            f"cannot use {p} as the compiled-model cache ({ex})"
            f"; set ${ENV_VAR} or pass cache_dir to a writable folder"
        ) from ex
    return p


def prune_cache(cache_dir: str | os.PathLike[str] | None = None, keep: int = 64) -> int:
    """Delete all but the ``keep`` most recently used compiled models (module file and numba
    cache files); returns how many were removed. Safe while other processes load modules:
    a removed model is simply regenerated on its next use."""
    root = cache_root(cache_dir)
    mods = sorted(root.glob("rospomdp_*.py"), key=lambda f: f.stat().st_atime, reverse=True)
    removed = 0
    for f in mods[keep:]:
        pyc = root / "__pycache__"
        for extra in pyc.glob(f.stem + ".*") if pyc.is_dir() else []:
            extra.unlink(missing_ok=True)
        f.unlink(missing_ok=True)
        removed += 1
    return removed


def module_path(root: Path, name: str) -> Path:
    return root / f"{name}.py"


def write_if_absent(path: Path, text: str) -> bool:
    """Write ``text`` atomically unless the file exists; True if this call wrote it."""
    if path.exists():
        return False
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return True


def _purge_numba_cache(path: Path) -> None:
    pyc = path.parent / "__pycache__"
    if pyc.is_dir():
        for f in pyc.glob(path.stem + ".*"):
            if f.suffix in (".nbi", ".nbc"):
                f.unlink(missing_ok=True)


def import_module(path: Path) -> ModuleType:
    """Import a generated module by path under its stem name (idempotent per process)."""
    name = path.stem
    if name in sys.modules:
        return sys.modules[name]
    for attempt in (0, 1):
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod  # before numba sees the functions (pitfall b)
        try:
            spec.loader.exec_module(mod)
            return mod
        except ModuleNotFoundError as ex:  # a cache written under a bad module name
            del sys.modules[name]
            if attempt:
                raise
            log.warning("numba cache of %s is unusable (%s); recompiling", path.name, ex)
            _purge_numba_cache(path)
        except BaseException:
            del sys.modules[name]
            raise
    raise AssertionError("unreachable")
