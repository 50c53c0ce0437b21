"""The skill-mapping file: which ROS service or action each action schema calls and how
(stdlib only).

Format (docs/skill-mapping.md): YAML (``.yaml``/``.yml``, read with PyYAML's ``safe_load``;
PyYAML is a dependency of rospy, so it is present wherever rospy is) or JSON (``.json``,
standard library). Everything is checked at load time; faults raise ``MappingError`` naming the
file and the key path (``actions.pick_unknown.request.obj``) with a "did you mean" hint.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NoReturn

from rospomdp.errors import ModelError, SourceRef, did_you_mean
from rospomdp.protocol.wire import ARG_RE, NAME_RE

MAPPING_VERSION = 1
DEFAULT_TIMEOUT = 60.0
DEFAULT_WAIT = 5.0
MAX_MAPPING_BYTES = 1024 * 1024
_TEMPLATE = re.compile(r"\{([^{}]*)\}")
_ROS_NAME = re.compile(r"^/?[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*$")
_FIELD = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_SRV_TYPE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*/[A-Za-z][A-Za-z0-9_]*$")
ON_INTERRUPT = ("report", "retry")
_TYPE_WORD = {"service": "a service", "action": "an action", "topic": "a message"}


class MappingError(ModelError):
    """A fault in a skill-mapping file."""


@dataclass(frozen=True)
class ActionSpec:
    """How one action schema is executed: service, type, request fields, response mapping."""

    name: str
    params: tuple[tuple[str, str], ...]  # (parameter, type)
    service: str  # template: '/{location2}'
    srv_type: str  # 'pkg/Name'
    request: tuple[tuple[str, Any], ...]  # (field, template or constant)
    response_field: str | None  # None: the response has no field we read (std_srvs/Empty)
    values: tuple[tuple[str, str], ...] | None  # raw response value -> observation symbol
    timeout: float = DEFAULT_TIMEOUT
    wait: float = DEFAULT_WAIT
    on_error: str | None = None
    on_timeout: str | None = None
    on_unavailable: str | None = None
    on_interrupt: str = "report"
    #: what ``Empty`` responses (no field) are reported as
    constant: str | None = None
    #: "service" (``service`` is a service name) or "action" (an actionlib server name: the
    #: goal is built like a request, the result read like a response)
    kind: str = "service"
    #: the feedback field logged as progress (None: the whole feedback message)
    feedback_field: str | None = None
    #: runtime monitor: a skill still running after this many seconds (the PLP runtime's
    #: high quantile, written by ``scaffold``) is stopped and reported as ``on_overrun``
    runtime_limit: float | None = None
    on_overrun: str | None = None
    #: progress monitor: the topic carrying the PLP's progress measure (None: not watched)
    progress: ProgressSpec | None = None
    #: ``kind == "topic"``: a message satisfying this condition is the ``constant`` symbol
    #: (detected); none within the timeout is ``on_timeout`` (not detected)
    condition: TopicCondition | None = None

    def bind(self, args: list[str]) -> dict[str, str]:
        """Parameter -> argument, after checking the count (objects are checked by Mapping)."""
        if len(args) != len(self.params):
            want = ", ".join(f"{p}:{t}" for p, t in self.params)
            raise ValueError(
                f"'{self.name}' takes {len(self.params)} argument(s) ({want}), got {len(args)}"
            )
        return {p: a for (p, _), a in zip(self.params, args, strict=True)}

    def service_name(self, binding: dict[str, str]) -> str:
        name = fill(self.service, binding)
        if not _ROS_NAME.match(name):
            raise ValueError(
                f"service name {name!r} (from {self.service!r}) is not a valid ROS name"
            )
        return name if name.startswith("/") else "/" + name

    def progress_topic(self, binding: dict[str, str]) -> str | None:
        """The progress-measure topic for these arguments (None: not monitored)."""
        if self.progress is None:
            return None
        return replace(self, service=self.progress.topic).service_name(binding)

    def request_fields(self, binding: dict[str, str]) -> dict[str, Any]:
        return {f: fill(v, binding) if isinstance(v, str) else v for f, v in self.request}

    def observation(self, raw: Any) -> str | None:
        """The symbol for a raw response value, or None if the mapping does not know it."""
        key = raw_key(raw)
        if self.values is None:
            return key
        return dict(self.values).get(key)


@dataclass(frozen=True)
class ProgressSpec:
    """A progress-measure topic: a message whose ``field`` changed at least every ``period``
    seconds (the PLP's ``progress_measure @frequency``: period = 1 / frequency) is progress;
    more than ``STALL_PERIODS`` periods without one flag the skill as stalled."""

    topic: str  # template, like a service name
    msg_type: str  # 'std_msgs/Float32'
    field: str | None  # None: the whole message
    period: float


#: a progress topic silent (or unchanged) for more than this many periods is a stall
STALL_PERIODS = 2.0


@dataclass(frozen=True)
class TopicCondition:
    """When a message of a topic-backed skill counts: its ``field`` (dotted path; None: the
    message itself) equals ``equals`` (if given) and lies in [``min``, ``max``] (if given)."""

    field: str | None
    equals: Any = None
    min: float | None = None
    max: float | None = None

    def value(self, msg: Any) -> Any:
        v = msg
        for part in (self.field or "").split("."):
            if part:
                v = getattr(v, part)
        return v

    def holds(self, msg: Any) -> bool:
        try:
            v = self.value(msg)
        except AttributeError:
            return False
        if self.equals is not None and raw_key(v) != raw_key(self.equals):
            return False
        if self.min is not None or self.max is not None:
            if isinstance(v, bool) or not isinstance(v, int | float):
                return False
            if self.min is not None and v < self.min:
                return False
            if self.max is not None and v > self.max:
                return False
        return True


def raw_key(raw: Any) -> str:
    """A response value as the string the mapping's ``values`` keys use (bools: true/false)."""
    if isinstance(raw, bool):
        return "true" if raw else "false"
    if isinstance(raw, bytes):
        return raw.decode("utf-8", errors="replace")
    return str(raw)


def fill(template: str, binding: dict[str, str]) -> str:
    """Replace each ``{param}`` by its argument (no other format syntax is interpreted)."""
    return _TEMPLATE.sub(lambda m: binding[m.group(1)], template)


@dataclass(frozen=True)
class Mapping:
    """A loaded, checked mapping file."""

    path: str
    actions: dict[str, ActionSpec]
    objects: dict[str, tuple[str, ...]] = field(default_factory=dict)
    srv_files: dict[str, str] = field(default_factory=dict)  # 'pkg/Name' -> absolute .srv path
    model: str | None = None
    model_hash: str | None = None
    action_files: dict[str, str] = field(default_factory=dict)  # 'pkg/Name' -> .action path

    def check_call(
        self, action: str, args: list[str], extra_objects: dict[str, list[str]] | None = None
    ) -> tuple[ActionSpec, dict[str, str]]:
        """The spec and binding for a request, or ValueError saying why it is refused.

        Only mapped actions pass; each argument must be a safe name and, where the mapping (or,
        for types the mapping does not list, the handshake) gives the type's objects, one of them.
        """
        spec = self.actions.get(action)
        if spec is None:
            hint = did_you_mean(action, self.actions)
            raise ValueError(
                f"action '{action}' is not in the mapping {Path(self.path).name}"
                + (f" ({hint})" if hint else "")
            )
        binding = spec.bind(args)
        for (p, t), a in zip(spec.params, args, strict=True):
            if not ARG_RE.match(a):
                raise ValueError(f"argument {p}={a!r} of '{action}' is not a plain name")
            allowed = self.objects.get(t)
            if allowed is None and extra_objects is not None:
                allowed = tuple(extra_objects.get(t, ())) or None
            if allowed is not None and a not in allowed:
                hint = did_you_mean(a, allowed)
                raise ValueError(
                    f"argument {p}={a!r} of '{action}' is not an object of type '{t}'"
                    + (f" ({hint})" if hint else f"; expected one of {', '.join(allowed[:12])}")
                )
        spec.service_name(binding)  # refuse arguments that do not make a valid ROS name
        return spec, binding


# ---- loading -------------------------------------------------------------------------------


def load_mapping(path: str | Path) -> Mapping:
    """Read and check a mapping file (YAML or JSON, chosen by the suffix)."""
    p = Path(path)
    src = SourceRef(str(p))
    try:
        data = p.read_bytes()
    except OSError as e:
        raise MappingError(f"cannot read the mapping file: {e.strerror}", src) from None
    if len(data) > MAX_MAPPING_BYTES:
        raise MappingError(f"mapping file is larger than {MAX_MAPPING_BYTES} bytes", src)
    text = data.decode("utf-8", errors="replace")
    if p.suffix == ".json":
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as e:
            raise MappingError(f"not valid JSON: {e.msg}", SourceRef(str(p), e.lineno)) from None
    elif p.suffix in (".yaml", ".yml"):
        try:
            import yaml  # PyYAML: rospy depends on it, so it is there wherever rospy is
        except ImportError:
            raise MappingError(
                "reading YAML needs PyYAML (Debian: python3-yaml)",
                src,
                "or write the mapping as .json",
            ) from None
        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as e:
            mark = getattr(e, "problem_mark", None)
            line = mark.line + 1 if mark is not None else None
            raise MappingError(
                f"not valid YAML: {getattr(e, 'problem', e)}", SourceRef(str(p), line)
            ) from None
    else:
        raise MappingError(f"unknown mapping format '{p.suffix}'", src, "use .yaml, .yml or .json")
    return parse_mapping(doc, p)


def parse_mapping(doc: Any, path: Path) -> Mapping:
    """Check a parsed mapping document; relative ``.srv`` paths are resolved from ``path``'s folder."""
    ctx = _Ctx(str(path))
    root = ctx.mapping_of(doc, "")
    ctx.keys(
        root,
        "",
        {"version", "model", "model_hash", "defaults", "objects", "srv", "action_files", "actions"},
    )
    version = root.get("version", MAPPING_VERSION)
    if version != MAPPING_VERSION:
        ctx.fail(
            "version", f"mapping version {version!r} is not supported (expected {MAPPING_VERSION})"
        )
    defaults = ctx.mapping_of(root.get("defaults", {}), "defaults")
    ctx.keys(defaults, "defaults", {"timeout", "wait"})
    d_timeout = ctx.seconds(defaults.get("timeout", DEFAULT_TIMEOUT), "defaults.timeout")
    d_wait = ctx.seconds(defaults.get("wait", DEFAULT_WAIT), "defaults.wait")

    objects: dict[str, tuple[str, ...]] = {}
    for t, objs in ctx.mapping_of(root.get("objects", {}), "objects").items():
        lst = ctx.list_of(objs, f"objects.{t}")
        for i, o in enumerate(lst):
            if not isinstance(o, str) or not ARG_RE.match(o):
                ctx.fail(f"objects.{t}[{i}]", f"object {o!r} is not a plain name")
        objects[str(t)] = tuple(lst)

    srv_files = _type_files(ctx, root, "srv", ".srv", path)
    action_files = _type_files(ctx, root, "action_files", ".action", path)

    actions: dict[str, ActionSpec] = {}
    for name, body in ctx.mapping_of(root.get("actions"), "actions").items():
        actions[str(name)] = _parse_action(ctx, str(name), body, d_timeout, d_wait)
    if not actions:
        ctx.fail("actions", "the mapping names no action")
    model = root.get("model")
    model_hash = root.get("model_hash")
    for key, v in (("model", model), ("model_hash", model_hash)):
        if v is not None and not isinstance(v, str):
            ctx.fail(key, "expected a string")
    return Mapping(str(path), actions, objects, srv_files, model, model_hash, action_files)


def _type_files(ctx: _Ctx, root: dict[Any, Any], key: str, ext: str, path: Path) -> dict[str, str]:
    """``{'pkg/Name': absolute path}`` of the ``srv`` or ``action_files`` section."""
    out: dict[str, str] = {}
    for t, f in ctx.mapping_of(root.get(key, {}), key).items():
        if not _SRV_TYPE.match(str(t)):
            ctx.fail(f"{key}.{t}", "a type is written 'package/Name'")
        if not isinstance(f, str):
            ctx.fail(f"{key}.{t}", f"expected the path of a {ext} file")
        fp = (path.parent / f).resolve()
        if not fp.is_file():
            ctx.fail(f"{key}.{t}", f"no {ext} file at {fp}")
        out[str(t)] = str(fp)
    return out


_ACTION_KEYS = {
    "params", "service", "action_server", "type", "request", "response", "feedback", "timeout",
    "wait", "on_error", "on_timeout", "on_unavailable", "on_interrupt", "topic", "condition",
    "monitor",
}  # fmt: skip


def _parse_action(ctx: _Ctx, name: str, body: Any, d_timeout: float, d_wait: float) -> ActionSpec:
    at = f"actions.{name}"
    if not NAME_RE.match(name):
        ctx.fail(at, f"action name {name!r} is not a plain identifier")
    b = ctx.mapping_of(body, at)
    ctx.keys(b, at, _ACTION_KEYS)
    params_doc = b.get("params", {})
    if isinstance(params_doc, list):  # [{robot: robot}, ...] or ["robot:robot", ...]
        items: list[tuple[Any, Any]] = []
        for i, it in enumerate(params_doc):
            if isinstance(it, dict) and len(it) == 1:
                items.extend(it.items())
            elif isinstance(it, str) and ":" in it:
                items.append(tuple(s.strip() for s in it.split(":", 1)))  # type: ignore[arg-type]
            else:
                ctx.fail(f"{at}.params[{i}]", "expected 'name: type'")
    else:
        items = list(ctx.mapping_of(params_doc, f"{at}.params").items())
    params = tuple((str(p), str(t)) for p, t in items)
    pnames = [p for p, _ in params]
    if len(set(pnames)) != len(pnames):
        ctx.fail(f"{at}.params", "a parameter is named twice")

    def template(s: Any, where: str) -> str:
        if not isinstance(s, str):
            ctx.fail(where, "expected a string")
        for ref in _TEMPLATE.findall(s):
            if ref not in pnames:
                hint = did_you_mean(ref, pnames)
                ctx.fail(
                    where,
                    f"'{{{ref}}}' is not a parameter of '{name}' (parameters: {', '.join(pnames) or 'none'})",
                    hint,
                )
        return s

    given = [k for k in ("service", "action_server", "topic") if k in b]
    if len(given) > 1:
        ctx.fail(
            f"{at}.{given[1]}", "give either 'service' or 'action_server' (or 'topic'), not several"
        )
    kind = {"action_server": "action", "topic": "topic"}.get(given[0] if given else "", "service")
    if kind == "action":
        service = template(b["action_server"], f"{at}.action_server")
    elif kind == "topic":
        service = template(b["topic"], f"{at}.topic")
    else:
        service = template(b.get("service", f"/{name}"), f"{at}.service")
    srv_type = b.get("type")
    if not isinstance(srv_type, str) or not _SRV_TYPE.match(srv_type):
        ctx.fail(
            f"{at}.type",
            f"expected {_TYPE_WORD[kind]} type 'package/Name'"
            + {"service": ", e.g. std_srvs/Trigger", "topic": ", e.g. std_msgs/Bool"}.get(kind, ""),
        )
    feedback = b.get("feedback")
    if feedback is not None and (kind != "action" or not isinstance(feedback, str)):
        ctx.fail(f"{at}.feedback", "expected the feedback field of an action_server entry")
    request = []
    for f, v in ctx.mapping_of(b.get("request", {}), f"{at}.request").items():
        if isinstance(v, str):
            v = template(v, f"{at}.request.{f}")
        elif not isinstance(v, bool | int | float):
            ctx.fail(f"{at}.request.{f}", "expected a template string or a constant")
        request.append((str(f), v))

    resp = ctx.mapping_of(b.get("response", {}), f"{at}.response")
    ctx.keys(resp, f"{at}.response", {"field", "values", "constant"})
    rfield = resp.get("field")
    constant = resp.get("constant")
    if rfield is None and constant is None:
        ctx.fail(f"{at}.response", "give the response 'field' to read (or a 'constant' symbol)")
    if rfield is not None and not isinstance(rfield, str):
        ctx.fail(f"{at}.response.field", "expected a field name")
    if constant is not None and not isinstance(constant, str):
        ctx.fail(f"{at}.response.constant", "expected an observation symbol")
    values = None
    if "values" in resp:
        vd = ctx.mapping_of(resp["values"], f"{at}.response.values")
        out = []
        for k, v in vd.items():
            if not isinstance(v, str):
                ctx.fail(f"{at}.response.values.{k}", "expected an observation symbol")
            out.append((raw_key(k), v))
        values = tuple(out)

    def symbol(key: str) -> str | None:
        v = b.get(key)
        if v is not None and not isinstance(v, str):
            ctx.fail(f"{at}.{key}", "expected an observation symbol or nothing")
        return v

    on_interrupt = b.get("on_interrupt", "report")
    if on_interrupt not in ON_INTERRUPT:
        ctx.fail(f"{at}.on_interrupt", f"expected one of {', '.join(ON_INTERRUPT)}")
    condition = _topic_entry(ctx, at, b, kind, bool(request), rfield, constant)
    runtime_limit, on_overrun, progress = _monitor(ctx, b.get("monitor", {}), f"{at}.monitor",
                                                   template)  # fmt: skip
    return ActionSpec(
        name=name,
        params=params,
        service=service,
        srv_type=srv_type,
        request=tuple(request),
        response_field=rfield,
        values=values,
        timeout=ctx.seconds(b.get("timeout", d_timeout), f"{at}.timeout"),
        wait=ctx.seconds(b.get("wait", d_wait), f"{at}.wait"),
        on_error=symbol("on_error"),
        on_timeout=symbol("on_timeout"),
        on_unavailable=symbol("on_unavailable"),
        on_interrupt=on_interrupt,
        constant=constant,
        kind=kind,
        feedback_field=feedback,
        runtime_limit=runtime_limit,
        on_overrun=on_overrun,
        progress=progress,
        condition=condition,
    )


def _topic_entry(
    ctx: _Ctx, at: str, b: dict[Any, Any], kind: str, request: bool, rfield: Any, constant: Any
) -> TopicCondition | None:
    """The condition of a ``topic`` entry (None for the other kinds), after its checks."""
    if kind != "topic":
        if "condition" in b:
            ctx.fail(f"{at}.condition", "only a 'topic' entry has a condition")
        return None
    if request:
        ctx.fail(f"{at}.request", "a topic entry sends nothing; it has no request")
    if constant is None or rfield is not None:
        ctx.fail(f"{at}.response", "a topic entry gives the symbol of a matching message "
                 "as 'constant' (e.g. {constant: detected}), and no field")  # fmt: skip
    if not isinstance(b.get("on_timeout"), str):
        ctx.fail(f"{at}.on_timeout", "a topic entry names the symbol reported when no "
                 "message matches in time (e.g. not_detected)")  # fmt: skip
    return _condition(ctx, b.get("condition", {}), f"{at}.condition")


def _condition(ctx: _Ctx, doc: Any, at: str) -> TopicCondition:
    d = ctx.mapping_of(doc, at)
    ctx.keys(d, at, {"field", "equals", "min", "max"})
    field_ = d.get("field")
    if field_ is not None and (
        not isinstance(field_, str) or not all(_FIELD.match(x) for x in field_.split("."))
    ):
        ctx.fail(f"{at}.field", "expected a message field name (dotted for nested fields)")
    eq = d.get("equals")
    if eq is not None and not isinstance(eq, str | bool | int | float):
        ctx.fail(f"{at}.equals", "expected a string, number or boolean")
    bounds: list[float | None] = []
    for k in ("min", "max"):
        v = d.get(k)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
            ctx.fail(f"{at}.{k}", "expected a number")
        bounds.append(None if v is None else float(v))
    if eq is None and bounds == [None, None]:
        ctx.fail(at, "give 'equals' and/or 'min'/'max': which messages count (as detected)")
    return TopicCondition(field_, eq, bounds[0], bounds[1])


def _monitor(
    ctx: _Ctx, doc: Any, at: str, template: Any
) -> tuple[float | None, str | None, ProgressSpec | None]:
    """The ``monitor`` section: ``runtime_limit`` + ``on_overrun``, and ``progress``."""
    d = ctx.mapping_of(doc, at)
    ctx.keys(d, at, {"runtime_limit", "on_overrun", "progress"})
    limit = d.get("runtime_limit")
    if limit is not None:
        limit = ctx.seconds(limit, f"{at}.runtime_limit")
    over = d.get("on_overrun")
    if (limit is None) != (over is None) or (over is not None and not isinstance(over, str)):
        ctx.fail(
            f"{at}.on_overrun" if limit is not None else f"{at}.runtime_limit",
            "give 'runtime_limit' (seconds: the PLP runtime's high quantile) together with "
            "'on_overrun' (the observation symbol of the PLP's failure, e.g. failure)",
        )
    progress = None
    if "progress" in d:
        pat = f"{at}.progress"
        p = ctx.mapping_of(d["progress"], pat)
        ctx.keys(p, pat, {"topic", "type", "field", "period"})
        topic = template(p.get("topic"), f"{pat}.topic")
        mtype = p.get("type")
        if not isinstance(mtype, str) or not _SRV_TYPE.match(mtype):
            ctx.fail(f"{pat}.type", "expected a message type 'package/Name', e.g. std_msgs/Float32")
        f = p.get("field")
        if f is not None and (not isinstance(f, str) or not _FIELD.match(f)):
            ctx.fail(f"{pat}.field", "expected a message field name")
        if "period" not in p:
            ctx.fail(f"{pat}.period", "give the period (s) of the PLP's progress measure "
                     "(1 / its frequency)")  # fmt: skip
        progress = ProgressSpec(topic, mtype, f, ctx.seconds(p["period"], f"{pat}.period"))
    return limit, over, progress


class _Ctx:
    def __init__(self, file: str):
        self.file = file

    def fail(self, where: str, msg: str, hint: str | None = None) -> NoReturn:
        construct = where or "(top level)"
        raise MappingError(msg, SourceRef(self.file, None, construct), hint)

    def mapping_of(self, v: Any, where: str) -> dict[Any, Any]:
        if not isinstance(v, dict):
            self.fail(where, f"expected a mapping, got {type(v).__name__}")
        return v

    def list_of(self, v: Any, where: str) -> list[Any]:
        if not isinstance(v, list):
            self.fail(where, f"expected a list, got {type(v).__name__}")
        return v

    def keys(self, d: dict[Any, Any], where: str, allowed: set[str]) -> None:
        for k in d:
            if k not in allowed:
                self.fail(
                    f"{where}.{k}" if where else str(k),
                    f"unknown key '{k}'; expected one of {', '.join(sorted(allowed))}",
                    did_you_mean(str(k), allowed),
                )

    def seconds(self, v: Any, where: str) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
            self.fail(where, f"expected a positive number of seconds, got {v!r}")
        return float(v)
