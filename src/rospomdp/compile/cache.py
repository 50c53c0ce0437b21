"""Disk cache of generated model modules, in the one form numba's cache hits across processes.

A module is a content-named ``.py`` file, written once and atomically, imported under its own
name registered in ``sys.modules`` before numba compiles it (pitfall b), so numba's
``cache=True`` files next to it load in later processes.

Beside them (``models/``), ``cached_model`` keeps the models a reader built, pickled under a
hash of what they were read from and of rospomdp's own sources, so a warm run does not parse
its files again (pyRDDLGym's parser is most of a warm RDDL run). Only a read that succeeded is
stored, so a file with an error is always read, and reported with its file and line.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import logging
import os
import pickle
import sys
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

from rospomdp.errors import RospomdpError

if TYPE_CHECKING:
    from rospomdp.model.pomdp import Model

log = logging.getLogger(__name__)

ENV_VAR = "ROSPOMDP_CACHE"
#: the sub-folder of read models (``cached_model``)
MODELS = "models"
#: bump when the pickled payload's layout changes
MODEL_FORMAT = "1"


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
    cache files) and read models (``models/``); returns how many were removed. Safe while other processes load modules:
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
    read = root / MODELS
    models = sorted(read.glob("*.pickle"), key=lambda f: f.stat().st_atime, reverse=True)
    for f in models[keep:] if read.is_dir() else []:
        f.unlink(missing_ok=True)
        removed += 1
    return removed


def module_path(root: Path, name: str) -> Path:
    return root / f"{name}.py"


def write_if_absent(path: Path, text: str | bytes) -> bool:
    """Write ``text`` atomically unless the file exists; True if this call wrote it."""
    if path.exists():
        return False
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb" if isinstance(text, bytes) else "w") as f:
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


@functools.cache
def package_hash(pkg: Path | None = None) -> str:
    """A hash of every source file of the rospomdp package (``pkg``: its folder; computed
    once per process): a cached read model is valid only for the code that built it."""
    pkg = pkg or Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for path in sorted(pkg.rglob("*.py")):
        h.update(str(path.relative_to(pkg)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def model_key(parts: Iterable[str | bytes]) -> str:
    """The cache key of a read model: its ``parts`` (what it was read from and with, in a
    fixed order), the payload format and ``package_hash()``."""
    h = hashlib.sha256(f"{MODEL_FORMAT}:{package_hash()}".encode())
    for part in parts:
        b = part.encode() if isinstance(part, str) else part
        h.update(len(b).to_bytes(8, "little"))  # unambiguous concatenation
        h.update(b)
    return h.hexdigest()[:32]


class _Collect(logging.Handler):
    """The reader's warnings, replayed when the model comes from the cache."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.records: list[tuple[str, int, str]] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append((record.name, record.levelno, record.getMessage()))


def cached_model(
    parts: Iterable[str | bytes],
    build: Callable[[], Model],
    cache_dir: str | os.PathLike[str] | None = None,
) -> Model:
    """``build()``'s model, from the cache when the same ``parts`` were built before by the
    same code. ``build`` runs when the entry is missing or unreadable; its model (with its
    grounding and content hash, so a warm run redoes neither) and the warnings it logged are
    stored, and those warnings are logged again on every hit. A ``build`` that raises
    stores nothing."""
    from rospomdp.model.pomdp import Model

    try:
        folder = cache_root(cache_dir) / MODELS
        folder.mkdir(exist_ok=True)
    except (RospomdpError, OSError) as ex:  # no cache: read the model, as without one
        log.info("read models are not cached (%s)", ex)
        return build()
    path = folder / f"{model_key(parts)}.pickle"
    if path.exists():
        try:
            with path.open("rb") as f:
                payload = pickle.load(f)
            model, records = payload["model"], payload["log"]
            if not isinstance(model, Model):
                raise TypeError(f"holds a {type(model).__name__}")
        except Exception as ex:  # a truncated or foreign file: read the model again
            log.info("cached model %s is unusable (%s); reading the files again", path.name, ex)
            path.unlink(missing_ok=True)
        else:
            os.utime(path)  # recently used (``prune_cache`` keeps these)
            log.debug("model %s from the cache (%s)", model.name, path.name)
            for name, level, message in records:
                logging.getLogger(name).log(level, "%s", message)
            return model
    collect = _Collect()
    root_logger = logging.getLogger("rospomdp")
    root_logger.addHandler(collect)
    try:
        model = build()
    finally:
        root_logger.removeHandler(collect)
    model.content_hash  # noqa: B018  (cached on the model, so it is pickled with it)
    try:
        model.grounding  # noqa: B018
    except Exception:  # the model's user meets the same error when grounding
        pass
    try:
        data = pickle.dumps({"model": model, "log": collect.records}, pickle.HIGHEST_PROTOCOL)
    except Exception as ex:  # a model holding something pickle refuses: just not cached
        log.info("model %s is not cached (%s)", model.name, ex)
        return model
    try:
        write_if_absent(path, data)
    except OSError as ex:  # a full disk, a read-only folder: the next run reads it again
        log.info("model %s is not cached (%s)", model.name, ex)
    return model
