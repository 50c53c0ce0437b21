"""RDDL front-end: read a domain + instance into the model, write a model as RDDL."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pathlib import Path

    from rospomdp.model.pomdp import Model


def read_rddl(path: str | Path, instance: str | int | None = None, **options: Any) -> Model:
    """Read an RDDL model (see ``rospomdp.io.rddl.reader.read_rddl``)."""
    from rospomdp.io.rddl.reader import read_rddl as _read

    return _read(path, instance, **options)


def write_rddl(model: Model, outdir: str | Path) -> tuple[Path, Path]:
    """Write ``model`` as an RDDL domain and instance (see ``writer.write_rddl``)."""
    from rospomdp.io.rddl.writer import write_rddl as _write

    return _write(model, outdir)


def convert_to_rddl(model: Model, outdir: str | Path) -> tuple[Path, Path]:
    """``rospomdp convert MODEL --to rddl OUTDIR``: the written domain and instance paths."""
    return write_rddl(model, outdir)


__all__ = ["read_rddl", "write_rddl", "convert_to_rddl"]
