"""One decision's search tree, read from a planner's arrays after ``plan``: the top branches
below the root (action -> observation -> action ...), small enough for an episode log.

The result is plain JSON data, the same shape for both planners::

    {"planner": "pomcp", "top": 3, "depth": 2, "workers": 1,
     "root": {"n": 500, "actions": [
         {"a": 4, "name": "check(1)", "n": 310, "q": 12.5,
          "obs": [{"o": 1, "name": "good", "n": 160, "node": {"n": 160, "actions": [...]}},
                  ...], "more_obs": 0},
         ...], "more_actions": 9}}

A node lists its ``top`` most visited actions (``top`` = 0: all of them) and each action its
``top`` most visited observations, down to ``depth`` action levels (1: the root's actions
only). ``more_actions`` / ``more_obs`` count the branches left out.

* POMCP: ``n`` is visits (prior virtual visits included, as in ``PlanInfo.n``) and ``q`` the
  action's mean return; a node's visits are the sum of its actions' visits, and an action's
  visits are its children's plus the simulations that ended or left the tree at it.
* DESPOT: an action's ``n`` is the trials through it and ``q`` its regularised lower bound
  ``l`` (``PlanInfo.q``), with ``lower`` / ``upper`` = (l, mu); a belief node's ``n`` is its
  scenarios (the root has K) with its own ``lower`` / ``upper``, and ``rho`` is an action's
  regularised immediate reward.

With ``threads`` > 1 the tree is worker 0's (``workers`` says how many trees the decision
averaged), so its root values are that tree's, not ``PlanInfo.q``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from rospomdp.solvers import despot_kernel as D
from rospomdp.solvers import pomcp_kernel as K

ObsName = Callable[[int, int], str | None]


def obs_namer(compiled: Any) -> ObsName:
    """``(action, obs id) -> symbol`` from the compiled model (None where it cannot decode)."""
    decode = getattr(compiled, "obs_symbol", None)

    def name(a: int, o: int) -> str | None:
        if decode is None:
            return None
        try:
            return str(decode(a, o))
        except Exception:  # hashed ids and the like: the id is all there is
            return None

    return name


def _take(order: list[Any], top: int) -> tuple[list[Any], int]:
    if top <= 0 or len(order) <= top:
        return order, 0
    return order[:top], len(order) - top


def _named(d: dict[str, Any], name: str | None) -> dict[str, Any]:
    if name is not None:
        d["name"] = name
    return d


# ---- POMCP ----------------------------------------------------------------------------------
def pomcp_tree(
    tree: K.TreeArrays,
    action_names: tuple[str, ...],
    top: int,
    depth: int,
    obs_name: ObsName | None = None,
    workers: int = 1,
) -> dict[str, Any] | None:
    """The top branches of a POMCP tree (``pomcp_kernel.TreeArrays``) from its root; None
    when there is no tree."""
    root = int(tree.cnt[K.C_ROOT])
    if root < 0 or int(tree.cnt[K.C_NODES]) == 0:
        return None
    nd, ed, eq, ht = tree.nd, tree.ed, tree.eq, tree.ht
    live = ht[ht[:, K.HT_EDGE] >= 0]
    live = live[np.argsort(live[:, K.HT_EDGE], kind="stable")]
    keys = live[:, K.HT_EDGE]

    def children(e: int) -> list[tuple[int, int]]:
        lo, hi = np.searchsorted(keys, [e, e + 1])
        return [(int(live[i, K.HT_OBS]), int(live[i, K.HT_CHILD])) for i in range(lo, hi)]

    def node(b: int, level: int) -> dict[str, Any]:
        edges = []
        e = int(nd[b, K.ND_FIRST])
        while e != -1:
            if ed[e, K.ED_VISITS] > 0:
                edges.append(e)
            e = int(ed[e, K.ED_NEXT])
        edges.sort(key=lambda x: (-int(ed[x, K.ED_VISITS]), int(ed[x, K.ED_ACT])))
        kept, more = _take(edges, top)
        out: dict[str, Any] = {"n": int(nd[b, K.ND_VISITS]), "actions": [], "more_actions": more}
        for e in kept:
            a = int(ed[e, K.ED_ACT])
            act: dict[str, Any] = {"a": a, "name": action_names[a] if action_names else str(a)}
            act.update(n=int(ed[e, K.ED_VISITS]), q=float(eq[e]))
            if level < depth:
                kids = sorted(children(e), key=lambda oc: (-int(nd[oc[1], K.ND_VISITS]), oc[0]))
                kids_kept, more_obs = _take(kids, top)
                act["obs"] = [
                    _named({"o": o}, obs_name(a, o) if obs_name else None)
                    | {"n": int(nd[c, K.ND_VISITS]), "node": node(c, level + 1)}
                    for o, c in kids_kept
                ]
                act["more_obs"] = more_obs
            out["actions"].append(act)
        return out

    return {"planner": "pomcp", "top": top, "depth": depth, "workers": workers,
            "root": node(root, 1)}  # fmt: skip


# ---- DESPOT ---------------------------------------------------------------------------------
def despot_tree(
    tree: D.DespotTree,
    action_names: tuple[str, ...],
    top: int,
    depth: int,
    obs_name: ObsName | None = None,
    workers: int = 1,
) -> dict[str, Any] | None:
    """The top branches of a DESPOT tree (``despot_kernel.DespotTree``) from its root; None
    when the root was never built."""
    if int(tree.cnt[D.C_NODES]) == 0:
        return None
    bi, bf, ai, af = tree.bi, tree.bf, tree.ai, tree.af

    def node(b: int, level: int) -> dict[str, Any]:
        out: dict[str, Any] = {
            "n": int(bi[b, D.B_N]),
            "lower": float(bf[b, D.B_L]),
            "upper": float(bf[b, D.B_MU]),
            "actions": [],
            "more_actions": 0,
        }
        first, count = int(bi[b, D.B_FIRST]), int(bi[b, D.B_NA])
        if first < 0 or count == 0:
            return out
        xs = sorted(
            range(first, first + count),
            key=lambda x: (-int(ai[x, D.A_VISITS]), -float(af[x, D.A_L]), int(ai[x, D.A_ACT])),
        )
        kept, out["more_actions"] = _take(xs, top)
        for x in kept:
            a = int(ai[x, D.A_ACT])
            act: dict[str, Any] = {"a": a, "name": action_names[a] if action_names else str(a)}
            act.update(
                n=int(ai[x, D.A_VISITS]),
                q=float(af[x, D.A_L]),
                lower=float(af[x, D.A_L]),
                upper=float(af[x, D.A_MU]),
                rho=float(af[x, D.A_RHO]),
            )
            if level < depth:
                c0, nc = int(ai[x, D.A_FIRST]), int(ai[x, D.A_NC])
                kids = sorted(range(c0, c0 + nc), key=lambda c: (-int(bi[c, D.B_N]), c))
                kids_kept, more_obs = _take(kids, top)
                act["obs"] = []
                for c in kids_kept:
                    o = int(bi[c, D.B_OBS])
                    entry = _named({"o": o}, obs_name(a, o) if obs_name else None)
                    act["obs"].append(entry | {"n": int(bi[c, D.B_N]), "node": node(c, level + 1)})
                act["more_obs"] = more_obs
            out["actions"].append(act)
        return out

    return {"planner": "despot", "top": top, "depth": depth, "workers": workers,
            "scenarios": int(bi[0, D.B_N]), "root": node(0, 1)}  # fmt: skip
