"""Service classes for a mapping: std/installed types by import, custom ``.srv`` files generated
at run time with Debian's genpy generators (no catkin needed).
"""

from __future__ import annotations

import importlib
import logging
import sys
import tempfile
from collections import defaultdict
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)


class ServiceTypeError(Exception):
    """A service type cannot be imported or generated."""


def generate_srv_modules(srv_files: dict[str, str], outroot: str | Path | None = None) -> Path:
    """Generate Python modules for ``{'pkg/Name': path.srv}`` under ``outroot`` (a temp dir by
    default), put it first on ``sys.path`` and return it. Both sides of a service must generate
    from identical text, or the md5 check of the connection fails."""
    import genpy.generate_initpy
    import genpy.generator

    root = Path(outroot) if outroot else Path(tempfile.mkdtemp(prefix="rospomdp_srv_"))
    by_pkg: dict[str, list[tuple[str, str]]] = defaultdict(list)
    for t, f in srv_files.items():
        pkg, name = t.split("/", 1)
        if Path(f).stem != name:
            raise ServiceTypeError(f"{f}: a .srv file for type '{t}' must be named {name}.srv")
        by_pkg[pkg].append((name, f))
    for pkg, files in by_pkg.items():
        if pkg in sys.modules:
            raise ServiceTypeError(
                f"package '{pkg}' is already imported from {getattr(sys.modules[pkg], '__file__', '?')};"
                " give the generated types another package name"
            )
        out = root / pkg / "srv"
        out.mkdir(parents=True, exist_ok=True)
        (root / pkg / "__init__.py").write_text("")
        gen = genpy.generator.SrvGenerator()
        rc = gen.generate_messages(pkg, [f for _, f in files], str(out), {})
        if rc:
            raise ServiceTypeError(f"genpy could not generate {pkg} from {[f for _, f in files]}")
        genpy.generate_initpy.write_modules(str(out))
        log.debug("generated %s.srv (%s) in %s", pkg, ", ".join(n for n, _ in files), out)
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    importlib.invalidate_caches()
    return root


def service_class(srv_type: str) -> Any:
    """The rospy service class for 'pkg/Name' (``std_srvs/Trigger`` -> std_srvs.srv.Trigger)."""
    pkg, name = srv_type.split("/", 1)
    try:
        mod = importlib.import_module(f"{pkg}.srv")
    except ImportError as e:
        raise ServiceTypeError(
            f"service type '{srv_type}': cannot import {pkg}.srv ({e}); "
            "install the package or give its .srv file in the mapping's 'srv' section"
        ) from None
    cls = getattr(mod, name, None)
    if cls is None or not hasattr(cls, "_request_class"):
        raise ServiceTypeError(f"service type '{srv_type}': {pkg}.srv has no service '{name}'")
    return cls
