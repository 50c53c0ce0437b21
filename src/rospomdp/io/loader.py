"""``load_model(path)``: one entry point that picks the front-end from what the path holds.

A folder with an ``environment*.xml`` is a PLP model; a folder or file with ``.rddl`` files is
an RDDL model. Readers live in ``io.plp`` and ``io.rddl``; this only dispatches.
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
    from rospomdp.io.rddl import read_rddl

    return read_rddl(path, **options)  # type: ignore[arg-type]
