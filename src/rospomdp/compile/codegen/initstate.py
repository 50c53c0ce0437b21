"""The generated ``init``: every state slot's default, the initial belief's facts, its
categorical choices of assignment bundles and its independent Bernoulli facts, as tables
read by one fixed function body (``INIT_BODY``)."""

from __future__ import annotations

from typing import Any

from rospomdp.compile.codegen.emit import float_array, int_array
from rospomdp.errors import ModelError, did_you_mean
from rospomdp.model.pomdp import Assignment, FluentDef, Model


def init_tables(m: Model) -> dict[str, str]:
    """Module constants read by ``INIT_BODY``: name -> value text."""
    g = m.grounding
    default = []
    for k in g.state.keys:
        f = m.fluents[k[0]]
        default.append(_value_int(m, f, f.default, f.src))
    facts = [_assign(m, a) for a in m.initial.facts]
    ch_start, opt_asg = [0], [0]
    opt_cum: list[float] = []
    asg: list[tuple[int, int]] = []
    for c in m.initial.choices:
        acc = 0.0
        for o in c.options:
            acc += float(o.weight)
            opt_cum.append(acc)
            asg.extend(_assign(m, x) for x in o.assignments)
            opt_asg.append(len(asg))
        ch_start.append(len(opt_cum))
    ber = [(_key_index(m, b.fluent, b.args, b.src), float(b.p)) for b in m.initial.bernoulli]
    return {
        "INIT_DEFAULT": int_array(default),
        "FACT_IDX": int_array([i for i, _ in facts]),
        "FACT_VAL": int_array([v for _, v in facts]),
        "N_CHOICES": str(len(m.initial.choices)),
        "CH_START": int_array(ch_start),
        "OPT_CUM": float_array(opt_cum),
        "OPT_ASG": int_array(opt_asg),
        "ASG_IDX": int_array([i for i, _ in asg]),
        "ASG_VAL": int_array([v for _, v in asg]),
        "BER_IDX": int_array([i for i, _ in ber]),
        "BER_P": float_array([p for _, p in ber]),
    }


INIT_BODY = """    for i in range(N_STATE):
        out[i] = INIT_DEFAULT[i]
    for k in range(FACT_IDX.shape[0]):
        out[FACT_IDX[k]] = FACT_VAL[k]
    for c in range(N_CHOICES):
        u = rand01(rng)
        o1 = CH_START[c + 1]
        chosen = o1 - 1
        for o in range(CH_START[c], o1):
            if u < OPT_CUM[o]:
                chosen = o
                break
        for k in range(OPT_ASG[chosen], OPT_ASG[chosen + 1]):
            out[ASG_IDX[k]] = ASG_VAL[k]
    for k in range(BER_IDX.shape[0]):
        out[BER_IDX[k]] = 1 if rand01(rng) < BER_P[k] else 0
"""


def _key_index(m: Model, fluent: str, args: tuple[str, ...], src: Any) -> int:
    f = m.fluents.get(fluent)
    if f is None or f.kind != "state":
        raise ModelError(
            f"initial belief assigns '{fluent}', which is not a state fluent",
            src,
            did_you_mean(fluent, [x.name for x in m.fluents_of("state")]),
        )
    try:
        idx = tuple(m.types[t].index(o) for t, o in zip(f.params, args, strict=True))
    except (ValueError, KeyError) as ex:
        raise ModelError(f"initial belief: bad arguments {args} for '{fluent}'", src) from ex
    return m.grounding.state.index[(fluent, idx)]


def _value_int(m: Model, f: FluentDef, v: Any, src: Any) -> int:
    if isinstance(v, str):
        if f.range not in m.types:
            raise ModelError(f"value '{v}' for '{f.name}' of range {f.range}", src)
        return m.types[f.range].index(v.lstrip("@"))
    return int(v)


def _assign(m: Model, a: Assignment) -> tuple[int, int]:
    i = _key_index(m, a.fluent, a.args, a.src)
    return i, _value_int(m, m.fluents[a.fluent], a.value, a.src)
