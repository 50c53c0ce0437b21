"""The IPPC 2011/2014 POMDP corpus shipped by the ``rddlrepository`` package.

Sixteen ``POMDP`` folders, of which four (CrossingTraffic, Elevators, SkillTeaching, Traffic)
appear in both years with byte-identical files: 12 distinct domains x 10 instances.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Problem:
    """One distinct IPPC POMDP domain: its folder and instance files (1..10, in order)."""

    name: str  # e.g. "sysadmin_pomdp"
    folder: Path
    instances: tuple[Path, ...]
    years: tuple[str, ...]


def _archive() -> Path:
    import rddlrepository

    return Path(rddlrepository.__file__).parent / "archive" / "competitions"


def _domain_name(domain: Path) -> str:
    import re

    m = re.search(r"\bdomain\s+([A-Za-z_][\w\-]*)\s*\{", domain.read_text(errors="replace"))
    return m.group(1) if m else domain.parent.parent.name.lower()


def ippc_pomdp() -> list[Problem]:
    """The distinct partially observed IPPC domains (deduplicated by file content)."""
    seen: dict[str, Problem] = {}
    for folder in sorted(_archive().glob("IPPC20*/*/POMDP")):
        dom = folder / "domain.rddl"
        if not dom.is_file():
            continue
        insts = sorted(folder.glob("instance*.rddl"), key=lambda p: int(p.stem[8:] or 0))
        h = hashlib.sha256(b"".join(p.read_bytes() for p in [dom, *insts])).hexdigest()
        year = folder.parent.parent.name
        if h in seen:
            p = seen[h]
            seen[h] = Problem(p.name, p.folder, p.instances, p.years + (year,))
        else:
            seen[h] = Problem(_domain_name(dom), folder, tuple(insts), (year,))
    return sorted(seen.values(), key=lambda p: p.name)


def problem(name: str) -> Problem:
    """One IPPC POMDP domain by (a prefix of) its domain name, e.g. ``sysadmin``."""
    from rospomdp.errors import ModelError, did_you_mean

    probs = ippc_pomdp()
    for p in probs:
        if p.name == name or p.name.startswith(name.lower()):
            return p
    raise ModelError(
        f"no IPPC POMDP domain '{name}'", hint=did_you_mean(name, [p.name for p in probs])
    )
