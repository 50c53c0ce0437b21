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
from statistics import NormalDist
from typing import Any

from rospomdp.ros.mapping import DEFAULT_TIMEOUT

#: timeout = max(MIN_TIMEOUT, FACTOR x the slowest plausible runtime), see runtime_bound()
MIN_TIMEOUT = 5.0
FACTOR = 2.0
#: the runtime monitor stops a skill still running past this quantile of its PLP runtime
RUNTIME_QUANTILE = 0.99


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
        if kind == "uniform":
            out.append(b)
        elif kind == "normal":
            out.append(a + 3 * math.sqrt(max(b, 0.0)))
        else:  # gamma, exp: a far quantile
            out.append(quantile(kind, a, b, 0.999))
    return out


def _plp_root(model: Any, name: str) -> Any:
    """The parsed XML root of action ``name``'s PLP file among ``model.sources`` (or None)."""
    src = next((s for s in model.sources if Path(s).stem == name and s.endswith(".xml")), None)
    if src is None or not Path(src).is_file():
        return None
    from defusedxml import ElementTree

    try:
        return ElementTree.parse(src).getroot()
    except Exception:
        return None


def _tag(el: Any) -> str:
    return str(el.tag).rsplit("}", 1)[-1]


def plp_runtimes(model: Any, name: str) -> list[tuple[str, str, float, float]]:
    """The runtime distributions of action ``name``'s PLP file: ``(given, kind, a, b)`` with
    ``given`` ``success``/``failure`` and ``kind`` ``uniform`` (a, b = bounds), ``normal``
    (mean, variance), ``gamma`` (shape, scale; a second parameter named ``...rate`` is turned
    into its scale) or ``exp`` (rate, 0); empty if the PLP gives none. Parameters that are
    formulas, not numbers, and ``other_dist`` are skipped (they cannot be sampled)."""
    root = _plp_root(model, name)
    if root is None:
        return []
    out = []
    for el in root.iter():
        if _tag(el) not in ("runtime_given_success", "runtime_given_failure"):
            continue
        given = "success" if _tag(el).endswith("success") else "failure"
        for d in el.iter():
            tag = _tag(d)
            vals = [(_tag(c), c.get("value")) for c in d]
            try:
                nums = [float(v) for _, v in vals]
                if tag == "uniform":
                    kv = dict(zip((k for k, _ in vals), nums, strict=True))
                    out.append((given, tag, kv["lower_bound"], kv["upper_bound"]))
                elif tag == "normal":
                    kv = dict(zip((k for k, _ in vals), nums, strict=True))
                    out.append((given, tag, kv["mean"], kv["variance"]))
                elif tag == "gamma" and len(nums) == 2:
                    scale = 1.0 / nums[1] if "rate" in vals[1][0] else nums[1]
                    out.append((given, tag, nums[0], scale))
                elif tag == "exp" and len(nums) == 1:
                    out.append((given, tag, nums[0], 0.0))
            except (KeyError, TypeError, ValueError, ZeroDivisionError):
                continue
    return out


def quantile(kind: str, a: float, b: float, q: float) -> float:
    """The ``q``-quantile of one runtime distribution of ``plp_runtimes`` (seconds)."""
    if not 0.0 < q < 1.0:
        raise ValueError(f"a runtime quantile is in (0, 1), got {q}")
    if kind == "uniform":
        return a + q * (b - a)
    if kind == "normal":
        return NormalDist(a, math.sqrt(b)).inv_cdf(q) if b > 0 else a
    if kind == "exp":
        return -math.log1p(-q) / a
    if kind == "gamma":
        lo, hi = 0.0, max(1.0, a)
        while _gamma_cdf(a, hi) < q:
            lo, hi = hi, 2 * hi
        for _ in range(100):  # bisection to double precision
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if _gamma_cdf(a, mid) < q else (lo, mid)
        return b * hi
    raise ValueError(f"no quantile for a {kind!r} runtime distribution")


def _gamma_cdf(k: float, x: float) -> float:
    """The regularised lower incomplete gamma function P(k, x) (series expansion)."""
    if x <= 0:
        return 0.0
    term = total = 1.0 / k
    n = 0
    while term > total * 1e-16 and n < 100000:
        n += 1
        term *= x / (k + n)
        total += term
    return min(1.0, total * math.exp(-x + k * math.log(x) - math.lgamma(k)))


def runtime_limit(model: Any, action: Any, q: float = RUNTIME_QUANTILE) -> float | None:
    """The ``q``-quantile of the action's PLP runtime (the largest over its success and failure
    distributions, conditional ones included): a skill still running then is overrunning.
    None if the PLP gives no runtime."""
    qs = [quantile(kind, a, b, q) for _, kind, a, b in plp_runtimes(model, action.name)]
    return max(qs) if qs else None


def failure_symbol(model: Any, action: Any) -> str | None:
    """The observation the model reads as the PLP's failure: ``failure`` (Achieve, Observe,
    Maintain) or ``not_detected`` (Detect); None if the action observes neither."""
    symbols = action_symbols(model, action)
    return next((s for s in ("failure", "not_detected") if s in symbols), None)


def progress_periods(model: Any, name: str) -> list[float]:
    """The periods (s, 1 / ``@frequency``) of the PLP's ``progress_measure`` entries."""
    root = _plp_root(model, name)
    out = []
    for el in root.iter() if root is not None else ():
        if _tag(el) == "progress_measure":
            try:
                f = float(el.get("frequency", ""))
            except ValueError:
                continue
            if f > 0:
                out.append(1.0 / f)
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
    runtime_quantile: float = RUNTIME_QUANTILE,
) -> list[Path]:
    """Write ``OUTDIR/mapping.yaml`` and ``OUTDIR/srv/<action>.srv`` (``OUTDIR/action/
    <action>.action`` and an ``action_server`` entry for the schemas named in ``actions``);
    returns the files written. An action whose PLP gives a runtime gets a runtime monitor
    (``runtime_limit``: the ``runtime_quantile`` of it; ``on_overrun``: its failure symbol);
    one with progress measures gets a progress topic ``/<action>/progress`` to publish.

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
        limit, fail = runtime_limit(model, a, runtime_quantile), failure_symbol(model, a)
        periods = progress_periods(model, a.name)
        monitor = []
        if limit is not None and fail is not None:
            monitor.append(f"runtime_limit: {math.ceil(limit * 1000) / 1000:g}, "
                           f"on_overrun: {_y(fail)}")  # fmt: skip
        if periods:
            monitor.append(f"progress: {{topic: {_y('/' + a.name + '/progress')}, type: "
                           f"std_msgs/Float32, field: data, period: {min(periods):g}}}")  # fmt: skip
        if monitor:  # a service call cannot be stopped: its monitor is left to the user
            lead = "    " if a.name in actions else "    # (a service cannot be stopped) "
            lines.append(f"{lead}monitor: {{{', '.join(monitor)}}}"
                         + (f"  # {runtime_quantile:g} quantile of the PLP runtime" if limit
                            is not None and fail is not None else ""))  # fmt: skip
    path = out / "mapping.yaml"
    path.write_text("\n".join(lines) + "\n")
    written.append(path)
    return written
