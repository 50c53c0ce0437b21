"""A JSON-able summary of a model (what ``rospomdp check`` prints) and its text rendering.

Only reads the model: objects per type, fluents, ground actions before/after pruning,
observations, the initial belief's support, goal, reward, horizon and discount. ``run`` and
``eval`` reuse it to describe the model they plan with.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

from rospomdp.model.expr import Op, to_text
from rospomdp.model.interpreter import initial_worlds
from rospomdp.model.pomdp import INVALID, Model

#: Enumerate the initial belief only when it has at most this many worlds.
MAX_WORLDS = 4096
#: In the text rendering, list the ground actions of a schema only up to this many.
MAX_LISTED = 30


def _n_worlds(model: Model) -> int:
    n = 1
    for c in model.initial.choices:
        n *= max(1, sum(1 for o in c.options if o.weight > 0))
    return n * 2 ** len(model.initial.bernoulli)


def summarize(model: Model, notes: tuple[str, ...] | list[str] = ()) -> dict[str, Any]:
    """Everything ``check`` reports about ``model``, as plain JSON-able data."""
    g = model.grounding
    types = {t.name: list(t.objects) for t in model.types.values() if not t.enum}
    enums = {t.name: list(t.objects) for t in model.types.values() if t.enum}

    def fluent_row(f: Any) -> dict[str, Any]:
        row: dict[str, Any] = {"name": f.name, "params": list(f.params), "range": f.range}
        if f.kind in ("state", "nonfluent"):
            row["default"] = f.default
        if f.kind == "state":
            row["changed_by_actions"] = f.cpf is not None
        if f.kind == "nonfluent":
            row["true"] = sorted(
                g.key_name(model, k)
                for k, v in model.nonfluent_values.items()
                if k[0] == f.name and v
            )
        if f.kind in ("interm", "observ") and f.cpf is not None:
            row["expr"] = to_text(f.cpf.expr)
        return row

    fluents = {
        kind: [fluent_row(f) for f in model.fluents_of(kind)]  # type: ignore[arg-type]
        for kind in ("state", "nonfluent", "interm", "observ")
    }
    after = Counter(a.schema for a in g.actions)
    actions = []
    for a in model.actions.values():
        before = math.prod(len(model.types[t].objects) for _, t in a.params)
        actions.append(
            {
                "name": a.name,
                "params": [[v, t] for v, t in a.params],
                "precondition": to_text(a.precondition),
                "observes": list(a.observes) if a.observes is not None else None,
                "meta": dict(a.meta),
                "ground_before": before,
                "ground_after": after.get(a.name, 0),
                "ground": [x.name for x in g.actions if x.schema == a.name],
            }
        )
    observations: dict[str, list[Any]] = {}
    for k in g.observ.keys:
        f = model.fluents[k[0]]
        name = g.key_name(model, k)
        if f.range in model.types:
            observations[name] = list(model.types[f.range].objects)
        elif f.range == "bool":
            observations[name] = [False, True]
        else:
            observations[name] = [f.range]
    belief: dict[str, Any] = {"n_worlds": _n_worlds(model)}
    if belief["n_worlds"] <= MAX_WORLDS:
        worlds = initial_worlds(model)
        keys = list(g.state.keys)
        common = [k for k in keys if len({w[1][k] for w in worlds}) == 1]
        varying = [k for k in keys if k not in set(common)]
        belief["common_true"] = sorted(
            g.key_name(model, k) for k in common if worlds and worlds[0][1][k] is True
        )
        belief["worlds"] = [
            {
                "probability": round(p, 12),
                "true": sorted(g.key_name(model, k) for k in varying if s[k] is True),
                "values": {
                    g.key_name(model, k): s[k] for k in varying if not isinstance(s[k], bool)
                },
            }
            for p, s in worlds
        ]
    else:
        belief["worlds"] = None
    return {
        "name": model.name,
        "hash": model.content_hash,
        "sources": list(model.sources),
        "types": types,
        "enums": enums,
        "fluents": fluents,
        "state_size": g.state.size,
        "actions": actions,
        "ground_actions": {"before": g.n_actions_unpruned, "after": len(g.actions)},
        "observations": observations,
        "invalid_observation": INVALID,
        "initial_belief": belief,
        "goal": None
        if model.goal is None
        else {"condition": to_text(model.goal.condition), "reward": model.goal.reward},
        "terminal": None if model.terminal is None else to_text(model.terminal),
        "reward": to_text(model.reward),
        "reward_terms": [
            to_text(t)
            for t in (
                model.reward.args
                if isinstance(model.reward, Op) and model.reward.op == "+"
                else (model.reward,)
            )
        ],
        "horizon": model.horizon,
        "discount": model.discount,
        "invalid_penalty": model.invalid_penalty,
        "notes": list(notes),
    }


def render_text(s: dict[str, Any]) -> str:
    """The summary as a plain-text report (one section per part of the model)."""
    out: list[str] = []
    w = out.append
    w(f"model {s['name']}  (hash {s['hash']})")
    w("")
    w("objects:")
    for t, objs in s["types"].items():
        w(f"  {t} ({len(objs)}): {', '.join(objs)}")
    w("fluents:")
    for kind in ("state", "nonfluent", "interm", "observ"):
        rows = s["fluents"][kind]
        if not rows:
            continue
        w(f"  {kind} ({len(rows)}):")
        for r in rows:
            sig = f"{r['name']}({', '.join(r['params'])})" if r["params"] else r["name"]
            extra = ""
            if kind == "state":
                extra = f" default={r['default']}" + (
                    "" if r["changed_by_actions"] else "  [no action changes it]"
                )
            elif kind == "nonfluent":
                extra = f" default={r['default']}; true: {', '.join(r['true']) or 'none'}"
            elif kind == "observ":
                extra = f" : {r['range']}"
            w(f"    {sig}{extra}")
    w(f"  ground state fluents: {s['state_size']}")
    ga = s["ground_actions"]
    w(f"actions: {ga['before']} ground before pruning, {ga['after']} after")
    for a in s["actions"]:
        params = ", ".join(f"{v}: {t}" for v, t in a["params"])
        cost = a["meta"].get("cost")
        w(f"  {a['name']}({params})" + (f"  cost {cost}" if cost is not None else ""))
        w(f"    pre: {a['precondition']}")
        w(f"    ground: {a['ground_before']} -> {a['ground_after']}")
        if 0 < a["ground_after"] <= MAX_LISTED:
            for name in a["ground"]:
                w(f"      {name}")
    w("observations:")
    for name, values in s["observations"].items():
        w(f"  {name}: {', '.join(str(v) for v in values)}")
    w(f"  any action: {s['invalid_observation']}")
    b = s["initial_belief"]
    w(f"initial belief: {b['n_worlds']} world(s)")
    if b["worlds"] is not None:
        w(f"  in every world: {', '.join(b['common_true']) or 'none'}")
        for i, world in enumerate(b["worlds"], 1):
            vals = ", ".join([*world["true"], *(f"{k}={v}" for k, v in world["values"].items())])
            w(f"  world {i}  p={world['probability']:g}: {vals or '(nothing else true)'}")
    else:
        w("  (too many worlds to list)")
    if s["goal"] is not None:
        w(
            f"goal: {s['goal']['condition']}  reward {s['goal']['reward']:g} (once, ends the "
            "episode)"
        )
    else:
        w("goal: none")
    if s["terminal"] is not None:
        w(f"terminal: {s['terminal']}")
    w("reward (sum of):")
    for t in s["reward_terms"]:
        w(f"  {t}")
    w(
        f"invalid action: penalty {s['invalid_penalty']:g}, state unchanged, observation "
        f"'{s['invalid_observation']}'"
    )
    w(f"horizon: {s['horizon']}   discount: {s['discount']:g}")
    if s["notes"]:
        w("notes:")
        for n in s["notes"]:
            w(f"  - {n}")
    return "\n".join(out)
