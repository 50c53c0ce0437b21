"""Service and action classes for a mapping: std/installed types by import, custom ``.srv`` and
``.action`` files generated at run time with Debian's genpy generators (no catkin needed).
"""

from __future__ import annotations

import importlib
import logging
import re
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


def message_class(msg_type: str) -> Any:
    """The rospy message class for 'pkg/Name' (``std_msgs/Bool`` -> std_msgs.msg.Bool)."""
    pkg, name = msg_type.split("/", 1)
    try:
        mod = importlib.import_module(f"{pkg}.msg")
    except ImportError as e:
        raise ServiceTypeError(
            f"message type '{msg_type}': cannot import {pkg}.msg ({e}); install the package"
        ) from None
    cls = getattr(mod, name, None)
    if cls is None or not hasattr(cls, "_slot_types"):
        raise ServiceTypeError(f"message type '{msg_type}': {pkg}.msg has no message '{name}'")
    return cls


# ---- actionlib ---------------------------------------------------------------------------
#: the message texts actionlib's genaction writes around an action's three parts
_ACTION_WRAPPERS = {
    "ActionGoal": "Header header\nactionlib_msgs/GoalID goal_id\n{n}Goal goal\n",
    "ActionResult": "Header header\nactionlib_msgs/GoalStatus status\n{n}Result result\n",
    "ActionFeedback": "Header header\nactionlib_msgs/GoalStatus status\n{n}Feedback feedback\n",
    "Action": "{n}ActionGoal action_goal\n{n}ActionResult action_result\n"
    "{n}ActionFeedback action_feedback\n",
}
_SEP = "\n" + "=" * 80 + "\nMSG: "


def _installed_msg_texts(root: Path) -> dict[str, list[str]]:
    """``.msg`` files for std_msgs/Header and actionlib_msgs' types, written from the installed
    modules' own definitions (Debian ships no ``.msg`` sources), so the md5 sums genpy computes
    are those of the installed classes; genpy's search path for them."""
    try:
        import actionlib_msgs.msg
        import std_msgs.msg
    except ImportError as e:
        raise ServiceTypeError(
            f"action types need actionlib_msgs and std_msgs ({e}); "
            "Debian: python3-actionlib-msgs python3-std-msgs"
        ) from None
    paths: dict[str, list[str]] = {}
    for pkg, mod, names in (
        ("std_msgs", std_msgs.msg, ("Header",)),
        ("actionlib_msgs", actionlib_msgs.msg, ("GoalID", "GoalStatus")),
    ):
        d = root / "_deps" / pkg
        d.mkdir(parents=True, exist_ok=True)
        for n in names:
            (d / f"{n}.msg").write_text(getattr(mod, n)._full_text.split(_SEP)[0])
        paths[pkg] = [str(d)]
    return paths


def expand_action(text: str, name: str) -> dict[str, str]:
    """The seven ``.msg`` texts of an ``.action`` file (goal ``---`` result ``---`` feedback),
    as actionlib's genaction expands them: ``{Name}Goal``, ``{Name}ActionGoal``, ..."""
    parts = re.split(r"^---\s*$", text, flags=re.M)
    if len(parts) != 3:
        raise ServiceTypeError(
            f"action '{name}': expected goal, result and feedback separated by two '---' "
            f"lines, found {len(parts) - 1} separator(s)"
        )
    out = {
        f"{name}{k}": p.strip("\n") + "\n"
        for k, p in zip(("Goal", "Result", "Feedback"), parts, strict=True)
    }
    out.update({f"{name}{k}": t.format(n=name) for k, t in _ACTION_WRAPPERS.items()})
    return out


def generate_action_modules(
    action_files: dict[str, str], outroot: str | Path | None = None
) -> Path:
    """Generate the message modules of ``{'pkg/Name': path.action}`` under ``outroot`` (a temp
    dir by default) and put it first on ``sys.path``. Both the server and the dispatcher must
    generate from identical text, or actionlib's topics refuse each other (md5 check)."""
    import genpy.generate_initpy
    import genpy.generator

    root = Path(outroot) if outroot else Path(tempfile.mkdtemp(prefix="rospomdp_action_"))
    if not action_files:
        return root
    by_pkg: dict[str, list[tuple[str, str]]] = defaultdict(list)
    for t, f in action_files.items():
        pkg, name = t.split("/", 1)
        if Path(f).stem != name:
            raise ServiceTypeError(
                f"{f}: an .action file for type '{t}' must be named {name}.action"
            )
        by_pkg[pkg].append((name, f))
    search = _installed_msg_texts(root)
    for pkg, files in by_pkg.items():
        if pkg in sys.modules and not (root / pkg).is_dir():
            raise ServiceTypeError(
                f"package '{pkg}' is already imported from {getattr(sys.modules[pkg], '__file__', '?')};"
                " give the generated types another package name"
            )
        src = root / "_msg" / pkg
        src.mkdir(parents=True, exist_ok=True)
        msgs = []
        for name, f in files:
            for mname, mtext in expand_action(Path(f).read_text(encoding="utf-8"), name).items():
                (src / f"{mname}.msg").write_text(mtext)
                msgs.append(str(src / f"{mname}.msg"))
        out = root / pkg / "msg"
        out.mkdir(parents=True, exist_ok=True)
        if not (root / pkg / "__init__.py").exists():
            (root / pkg / "__init__.py").write_text("")
        gen = genpy.generator.MsgGenerator()
        rc = gen.generate_messages(pkg, msgs, str(out), {**search, pkg: [str(src)]})
        if rc:
            raise ServiceTypeError(f"genpy could not generate {pkg} from {[f for _, f in files]}")
        genpy.generate_initpy.write_modules(str(out))
        log.debug("generated %s.msg actions (%s) in %s", pkg, ", ".join(n for n, _ in files), out)
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    importlib.invalidate_caches()
    return root


def action_class(action_type: str) -> Any:
    """The ``{Name}Action`` message class for 'pkg/Name' (its goal, result and feedback types
    are the attributes actionlib reads from it)."""
    pkg, name = action_type.split("/", 1)
    try:
        mod = importlib.import_module(f"{pkg}.msg")
    except ImportError as e:
        raise ServiceTypeError(
            f"action type '{action_type}': cannot import {pkg}.msg ({e}); "
            "install the package or give its .action file in the mapping's 'action_files' section"
        ) from None
    cls = getattr(mod, f"{name}Action", None)
    if cls is None or not hasattr(mod, f"{name}Goal"):
        raise ServiceTypeError(f"action type '{action_type}': {pkg}.msg has no action '{name}'")
    return cls


def action_parts(action_type: str) -> tuple[Any, Any, Any, Any]:
    """(Action, Goal, Result, Feedback) classes of 'pkg/Name'."""
    cls = action_class(action_type)
    pkg, name = action_type.split("/", 1)
    mod = importlib.import_module(f"{pkg}.msg")
    return (
        cls,
        getattr(mod, f"{name}Goal"),
        getattr(mod, f"{name}Result"),
        getattr(mod, f"{name}Feedback"),
    )
