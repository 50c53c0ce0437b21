"""``load_model(path)``: one entry point that picks the front-end from what the path holds.

A folder with an ``environment*.xml`` is a PLP model; a folder or file with ``.rddl`` files is
an RDDL model. Readers live in ``io.plp`` and ``io.rddl``; this dispatches, and keeps RDDL
models in the model cache (``compile.cache.cached_model``): pyRDDLGym's parser is most of a
warm run, and the key (``rddl_key_parts``) holds every file the reader may read, so editing
any of them reads the model again.
"""

from __future__ import annotations

from pathlib import Path

from rospomdp.errors import ModelError, SourceRef
from rospomdp.model.pomdp import Model


def model_kind(path: str | Path) -> str:
    """'plp' or 'rddl' for a model path, or raise ModelError saying what was expected."""
    p = Path(path)
    if not p.exists():
        raise ModelError("no such file or folder", SourceRef(str(p)))
    if p.is_file():
        if p.suffix in (".rddl", ".rddl2"):
            return "rddl"
        raise ModelError(
            "not a model: expected a folder with PLP files and an environment*.xml, "
            "or RDDL domain/instance files",
            SourceRef(str(p)),
        )
    names = [c.name for c in p.iterdir() if c.is_file()]
    if any(n.startswith("environment") and n.endswith(".xml") for n in names):
        return "plp"
    if any(n.endswith((".rddl", ".rddl2")) for n in names):
        return "rddl"
    raise ModelError(
        "this folder holds neither an environment*.xml (PLP model) nor .rddl files",
        SourceRef(str(p)),
    )


def load_model(path: str | Path, **options: object) -> Model:
    """Read a model with the front-end its path calls for; ``options`` go to that reader."""
    kind = model_kind(path)
    if kind == "plp":
        from rospomdp.io.plp import read_plp_folder

        return read_plp_folder(path, **options)  # type: ignore[arg-type]
    from rospomdp.compile.cache import cached_model
    from rospomdp.io.rddl import read_rddl

    return cached_model(
        rddl_key_parts(path, options),
        lambda: read_rddl(path, **options),  # type: ignore[arg-type]
    )


def rddl_key_parts(path: str | Path, options: dict[str, object]) -> list[str | bytes]:
    """What an RDDL read depends on besides the code: the path, the options (the limits as
    the environment sets them), pyRDDLGym's version, and the name and bytes of every RDDL
    file in the model's folder and in the initial-state folder the reader may use (a
    superset of the files it reads)."""
    from importlib.metadata import version

    from rospomdp.io.rddl.source import RDDL_SUFFIXES
    from rospomdp.model.limits import resolve

    p = Path(path).resolve()
    folder = p if p.is_dir() else p.parent
    init = options.get("initial_state")
    folders = [folder]
    if init is None or init is True:  # ``read_rddl`` looks in an ``*init*`` sub-folder
        folders += sorted(d for d in folder.iterdir() if d.is_dir() and "init" in d.name.lower())
    elif init is not False:
        q = Path(init).resolve()  # type: ignore[arg-type]
        folders.append(q if q.is_dir() else q.parent)
    limits = resolve(options.get("limits"))  # type: ignore[arg-type]
    parts: list[str | bytes] = [
        "rddl",
        str(p),
        repr(sorted((k, repr(v)) for k, v in options.items() if k != "limits")),
        repr(limits),
        version("pyRDDLGym"),
    ]
    for d in folders:
        for f in sorted(d.iterdir()):
            if f.is_file() and f.suffix in RDDL_SUFFIXES:
                parts += [str(f), f.read_bytes()]
    return parts
