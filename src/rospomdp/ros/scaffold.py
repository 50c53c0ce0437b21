"""``rospomdp ros scaffold MODEL OUTDIR``: a skill mapping and matching ``.srv`` (and, with
``--actions``, ``.action``) files from a model.

For each action schema: ``srv/<action>.srv`` with one ``string`` request field per execution
parameter (in order) and ``string result``; a mapping entry calling ``/<action>`` with those
fields, mapping each observation symbol of the action to itself, and a timeout from the PLP's
runtime distributions. Planner-side only: it reads the model (the dispatcher never imports it).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

from rospomdp.ros.mapping import DEFAULT_TIMEOUT

#: timeout = max(MIN_TIMEOUT, FACTOR x the slowest plausible runtime), see runtime_bound()
MIN_TIMEOUT = 5.0
FACTOR = 2.0


def _clean(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]", "_", name.lstrip("?$")) or "arg"


def action_symbols(model: Any, action: Any) -> tuple[str, ...]:
    """The observation symbols an action can report, in observation-value order."""
    names = (
        action.observes
        if action.observes is not None
        else tuple(f.name for f in model.fluents_of("observ"))
    )
    out: list[str] = []
    for n in names:
        f = model.fluents[n]
        if f.range in model.types:
            out.extend(model.types[f.range].objects)
        elif f.range == "bool":
            out.extend(("false", "true"))
    return tuple(dict.fromkeys(out))


def runtime_bound(model: Any, action: Any) -> float | None:
    """The slowest plausible runtime (s) of an action: the upper bound of a uniform, mean + 3 sd
    of a normal, over its success and failure runtime distributions; None if it has none.

    Read from ``action.meta`` keys ``runtime_success``/``runtime_failure``/``runtime``
    (``uniform(lo,hi)``, ``normal(mean,variance)``) or, failing that, from the action's PLP
    file among ``model.sources``.
    """
    meta = dict(action.meta)
    texts = [meta[k] for k in ("runtime_success", "runtime_failure", "runtime") if k in meta]
    bounds = [b for t in texts if (b := _parse_dist_text(t)) is not None]
    if not bounds:
        bounds = _runtime_from_plp(model, action.name)
    return max(bounds) if bounds else None


def _parse_dist_text(text: str) -> float | None:
    m = re.match(r"\s*(uniform|normal)\s*\(\s*([-\d.eE+]+)\s*,\s*([-\d.eE+]+)\s*\)", text)
    if not m:
        return None
    a, b = float(m.group(2)), float(m.group(3))
    return b if m.group(1) == "uniform" else a + 3 * math.sqrt(max(b, 0.0))


def _runtime_from_plp(model: Any, name: str) -> list[float]:
    out = []
    for _, kind, a, b in plp_runtimes(model, name):
        out.append(b if kind == "uniform" else a + 3 * math.sqrt(max(b, 0.0)))
    return out


def plp_runtimes(model: Any, name: str) -> list[tuple[str, str, float, float]]:
    """The runtime distributions of action ``name``'s PLP file: ``(given, kind, a, b)`` with
    ``given`` ``success``/``failure``, ``kind`` ``uniform`` (a, b = bounds) or ``normal``
    (a, b = mean, variance); empty if the PLP gives none."""
    src = next((s for s in model.sources if Path(s).stem == name and s.endswith(".xml")), None)
    if src is None or not Path(src).is_file():
        return []
    from defusedxml import ElementTree

    try:
        root = ElementTree.parse(src).getroot()
    except Exception:
        return []
    out = []
    for el in root.iter():
        if not el.tag.endswith(("runtime_given_success", "runtime_given_failure")):
            continue
        given = "success" if el.tag.endswith("success") else "failure"
        for d in el.iter():
            tag = d.tag.rsplit("}", 1)[-1]
            vals = {c.tag.rsplit("}", 1)[-1]: c.get("value") for c in d}
            try:
                if tag == "uniform":
                    out.append((given, tag, float(vals["lower_bound"]), float(vals["upper_bound"])))
                elif tag == "normal":
                    out.append((given, tag, float(vals["mean"]), float(vals["variance"])))
            except (KeyError, TypeError, ValueError):
                continue
    return out


def timeout_for(model: Any, action: Any) -> float:
    bound = runtime_bound(model, action)
    if bound is None:
        return DEFAULT_TIMEOUT
    return float(max(MIN_TIMEOUT, math.ceil(FACTOR * bound)))


def srv_text(action: Any) -> str:
    fields = "".join(f"string {_clean(p)}\n" for p, _ in action.params)
    return f"{fields}---\nstring result\n"


def action_text(action: Any) -> str:
    """An ``.action`` file: the goal like the ``.srv`` request, ``string result``, and a
    ``float32 progress`` feedback (0..1)."""
    return f"{srv_text(action)}---\nfloat32 progress\n"


def _y(v: Any) -> str:
    """A YAML scalar (JSON strings are valid YAML)."""
    return json.dumps(v)


def scaffold(
    model: Any,
    outdir: str | Path,
    package: str = "rospomdp_skills",
    actions: tuple[str, ...] | list[str] = (),
) -> list[Path]:
    """Write ``OUTDIR/mapping.yaml`` and ``OUTDIR/srv/<action>.srv`` (``OUTDIR/action/
    <action>.action`` and an ``action_server`` entry for the schemas named in ``actions``);
    returns the files written.

    Edit the result to match your robot: service names (they may use ``{param}``), request
    field names, and the raw response values your skills return.
    """
    unknown = [a for a in actions if a not in model.actions]
    if unknown:
        from rospomdp.errors import ModelError, did_you_mean

        raise ModelError(
            f"scaffold --actions: '{unknown[0]}' is not an action of model {model.name} "
            f"(actions: {', '.join(model.actions)})",
            None,
            did_you_mean(unknown[0], model.actions),
        )
    out = Path(outdir)
    (out / "srv").mkdir(parents=True, exist_ok=True)
    if actions:
        (out / "action").mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    used_types: dict[str, None] = {}
    lines = [
        f"# Skill mapping for model {model.name} (content hash {model.content_hash}),",
        "# generated by `rospomdp ros scaffold`. See docs/skill-mapping.md.",
        "# Pin the model the planner must load (the handshake is refused otherwise):",
        f"#   model_hash: {model.content_hash}",
        "version: 1",
        f"model: {_y(model.name)}",
        "defaults: {timeout: 60, wait: 5}",
        "srv:",
    ]
    for a in model.actions.values():
        for _, t in a.params:
            used_types[t] = None
        if a.name in actions:
            continue
        path = out / "srv" / f"{a.name}.srv"
        path.write_text(srv_text(a))
        written.append(path)
        lines.append(f"  {package}/{a.name}: {_y('srv/' + path.name)}")
    if actions:
        lines.append("action_files:")
    for name in actions:
        path = out / "action" / f"{name}.action"
        path.write_text(action_text(model.actions[name]))
        written.append(path)
        lines.append(f"  {package}/{name}: {_y('action/' + path.name)}")
    lines.append("objects:")
    for t in used_types:
        lines.append(f"  {t}: [{', '.join(_y(o) for o in model.types[t].objects)}]")
    lines.append("actions:")
    for a in model.actions.values():
        params = [(_clean(p), t) for p, t in a.params]
        symbols = action_symbols(model, a)
        runtime = runtime_bound(model, a)
        lines.append(f"  {a.name}:")
        lines.append(f"    params: {{{', '.join(f'{p}: {t}' for p, t in params)}}}")
        key = "action_server" if a.name in actions else "service"
        lines.append(f"    {key}: {_y('/' + a.name)}")
        lines.append(f"    type: {package}/{a.name}")
        if params:
            fields = ", ".join(f"{p}: {_y('{' + p + '}')}" for p, _ in params)
            lines.append(f"    request: {{{fields}}}")
        values = ", ".join(f"{_y(s)}: {_y(s)}" for s in (*symbols, "invalid"))
        lines.append(f"    response: {{field: result, values: {{{values}}}}}")
        if a.name in actions:
            lines.append("    feedback: progress")
        note = f"  # 2 x runtime bound {runtime:g} s" if runtime is not None else "  # no runtime"
        lines.append(f"    timeout: {timeout_for(model, a):g}{note}")
    path = out / "mapping.yaml"
    path.write_text("\n".join(lines) + "\n")
    written.append(path)
    return written
