"""Evaluations -> one self-contained HTML page (inline CSS and SVG; no script, font or image
is fetched, so the file opens offline and can be mailed or archived as it is).

Layout: a comparison of every evaluation on shared axes (success rate with its Wilson
interval, distributions of discounted return, steps and planning time per decision, mean
cumulative reward by step), then per evaluation its episodes table and, per episode with a
log, the timeline, belief marginals, cumulative reward, planning times and each decision's
root search (the logged root actions' visit counts and values; ``EpisodeConfig.log_root``
sets how many are logged), expandable to the top branches below it where the log recorded
them (``EpisodeConfig.record_search``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from html import escape
from typing import Any

from rospomdp.report import svg
from rospomdp.report.data import EpisodeTrace, Evaluation

_CSS = """
body{font-family:sans-serif;margin:1.5em auto;max-width:1200px;color:#222;padding:0 1em}
h1{font-size:1.5em} h2{font-size:1.25em;border-bottom:1px solid #ccc;margin-top:2em}
h3{font-size:1.05em} table{border-collapse:collapse;font-size:12px;margin:.5em 0}
td,th{border:1px solid #ddd;padding:2px 6px;text-align:left;vertical-align:top}
th{background:#f4f4f4} td.num{text-align:right;font-variant-numeric:tabular-nums}
.ok{color:#007a3d} .bad{color:#b00020} .swatch{display:inline-block;width:10px;height:10px;
margin-right:4px} details{margin:.3em 0} summary{cursor:pointer} .charts{display:flex;
flex-wrap:wrap;gap:1em} figure{margin:0} figcaption{font-size:12px;color:#555}
.note{font-size:12px;color:#555} .scroll{max-height:420px;overflow:auto}
button{margin-right:.5em}
ul.tree{list-style:none;padding-left:1.3em;margin:0;font-size:12px;border-left:1px dotted #bbb}
ul.tree li{margin:.15em 0} .act{font-weight:600} .obs{color:#35608a}
"""

_JS = """
function setAll(open){document.querySelectorAll('details').forEach(function(d){d.open=open;});}
document.getElementById('expand-all').addEventListener('click',function(){setAll(true);});
document.getElementById('collapse-all').addEventListener('click',function(){setAll(false);});
"""


def _fmt(v: Any, digits: int = 2) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "n/a"
        return f"{v:.{digits}f}"
    return str(v)


def _mean_ci(ev: Evaluation, key: str, sign: str = "+") -> str:
    s = ev.summary(key)
    if s.n == 0:
        return "n/a"
    lo, hi = s.ci95
    if s.n < 2:
        return f"{s.mean:{sign}.2f}"
    return (
        f"{s.mean:{sign}.2f} ± {s.stderr:.2f} "
        f"<span class=note>[{lo:{sign}.2f}, {hi:{sign}.2f}]</span>"
    )


def differing_settings(evals: Sequence[Evaluation]) -> list[str]:
    """Setting names whose values are not the same in every evaluation."""
    keys: list[str] = []
    for ev in evals:
        keys += [k for k in ev.settings if k not in keys]
    return [k for k in keys if len({repr(ev.settings.get(k)) for ev in evals}) > 1]


def _figure(chart: str, caption: str) -> str:
    return f"<figure>{chart}<figcaption>{escape(caption)}</figcaption></figure>"


def comparison(evals: Sequence[Evaluation]) -> str:
    colours = [svg.colour(i) for i in range(len(evals))]
    diff = differing_settings(evals)
    head = "".join(f"<th>{escape(k)}</th>" for k in diff)
    rows = []
    for i, ev in enumerate(evals):
        p, lo, hi = ev.success_interval()
        cells = "".join(f"<td>{escape(_fmt(ev.settings.get(k)))}</td>" for k in diff)
        pt = svg.fmt(sum(ev.per_decision_times()) / max(len(ev.per_decision_times()), 1))
        rows.append(
            f'<tr><td><span class=swatch style="background:{colours[i]}"></span>'
            f'<a href="#ev{i}">{escape(ev.label)}</a></td>{cells}'
            f"<td class=num>{ev.episodes}</td>"
            f"<td class=num>{ev.successes}/{ev.episodes} = {_fmt(p)} "
            f"<span class=note>[{_fmt(lo)}, {_fmt(hi)}]</span></td>"
            f"<td class=num>{_mean_ci(ev, 'discounted_return')}</td>"
            f"<td class=num>{_mean_ci(ev, 'total_reward')}</td>"
            f"<td class=num>{_mean_ci(ev, 'steps', '')}</td><td class=num>{pt}</td></tr>"
        )
    table = (
        f"<table><tr><th>evaluation</th>{head}<th>episodes</th><th>success [95% Wilson]</th>"
        "<th>discounted return ± s.e. [95% CI]</th><th>undiscounted return</th><th>steps</th>"
        f"<th>planning s / decision</th></tr>{''.join(rows)}</table>"
    )
    names = [ev.label for ev in evals]
    charts = [
        _figure(
            svg.interval_chart(
                [(n, *ev.success_interval()) for n, ev in zip(names, evals, strict=True)],
                "success rate",
                colours=colours,
            ),
            "Success rate with its 95% Wilson interval.",
        )
    ]
    for key, what in (("discounted_return", "discounted return"), ("steps", "steps")):
        groups = []
        for n, ev in zip(names, evals, strict=True):
            s = ev.summary(key)
            mci = (s.mean, *s.ci95) if s.n > 1 else None
            vals = [float(r[key]) for r in ev.rows if r.get(key) is not None]
            groups.append((n, vals, mci))
        if any(g[1] for g in groups):
            charts.append(
                _figure(
                    svg.distribution_chart(groups, what, colours=colours),
                    f"{what.capitalize()} of each episode (dots), quartiles and median (box), "
                    "mean and its 95% interval (black).",
                )
            )
    groups_t = [(n, ev.per_decision_times(), None) for n, ev in zip(names, evals, strict=True)]
    if any(g[1] for g in groups_t):
        charts.append(
            _figure(
                svg.distribution_chart(groups_t, "planning seconds per decision", colours=colours),
                "Planning time of every decision (the episode means where no log was read).",
            )
        )
    curves = []
    for n, ev in zip(names, evals, strict=True):
        curve = mean_cumulative_reward(ev.traces)
        if curve:
            curves.append((n, list(range(1, len(curve) + 1)), curve))
    if curves:
        charts.append(
            _figure(
                svg.line_chart(
                    curves,
                    "step",
                    "mean cumulative reward",
                    colours=[colours[names.index(c[0])] for c in curves],
                ),
                "Mean cumulative reward by step over the episodes (an ended episode keeps its "
                "final total).",
            )
        )
    return f'<section id="compare"><h2>Comparison</h2>{table}<div class=charts>{"".join(charts)}</div></section>'


def mean_cumulative_reward(traces: Sequence[EpisodeTrace]) -> list[float]:
    """Mean over episodes of the reward summed up to each step; episodes that ended earlier
    count with their final total, so the curve ends at the mean undiscounted return."""
    cums = []
    for tr in traces:
        rewards = [s.get("reward") for s in tr.steps]
        if not rewards or any(r is None for r in rewards):
            continue
        acc, c = 0.0, []
        for r in rewards:
            acc += float(r or 0.0)
            c.append(acc)
        cums.append(c)
    if not cums:
        return []
    n = max(len(c) for c in cums)
    return [sum(c[min(t, len(c) - 1)] for c in cums) / len(cums) for t in range(n)]


def _episode_rows(ev: Evaluation, idx: int, detailed: int) -> str:
    rows = []
    for j, r in enumerate(ev.rows):
        seed = r.get("seed")
        ok = bool(r["reached_goal"])
        link = f'<a href="#ev{idx}-ep{j}">{seed}</a>' if j < detailed else escape(str(seed))
        rows.append(
            f"<tr><td>{link}</td><td class={'ok' if ok else 'bad'}>{_fmt(ok)}</td>"
            f"<td class=num>{_fmt(r.get('discounted_return'))}</td>"
            f"<td class=num>{_fmt(r.get('total_reward'))}</td><td class=num>{r.get('steps')}</td>"
            f"<td class=num>{_fmt(r.get('mean_planning_time'), 4)}</td>"
            f"<td>{escape(str(r.get('reason', '')))}</td></tr>"
        )
    return (
        "<div class=scroll><table><tr><th>seed</th><th>goal</th><th>discounted return</th>"
        "<th>total reward</th><th>steps</th><th>planning s / decision</th><th>end</th></tr>"
        f"{''.join(rows)}</table></div>"
    )


def _search(planning: dict[str, Any], chosen: str) -> str:
    """One decision's root: the logged root actions' visit counts as bars, values Q as text."""
    root = planning.get("root") or []
    if not root:
        return "<p class=note>no search statistics in the log for this decision</p>"
    names = [str(e.get("name", e.get("a"))) for e in root]
    rows = [
        (nm, float(e.get("n", 0)), f"n={e.get('n', 0)}  Q={float(e.get('q', math.nan)):+.1f}")
        for nm, e in zip(names, root, strict=True)
    ]
    hi = names.index(chosen) if chosen in names else None
    chart = svg.hbar_chart(rows, "visits", highlight=hi)
    tree = planning.get("search")
    return chart + search_tree(tree) if isinstance(tree, dict) else chart


def _stats(d: dict[str, Any]) -> str:
    """A branch's numbers: visits (DESPOT: trials, or scenarios at a belief node), the value
    and, for DESPOT, the [lower, upper] bounds."""
    parts = [f"n={d.get('n', 0)}"]
    if "q" in d:
        parts.append(f"Q={_fmt(float(d['q']))}")
    if "lower" in d and "upper" in d:
        parts.append(f"[{_fmt(float(d['lower']))}, {_fmt(float(d['upper']))}]")
    return escape(" ".join(parts))


def _tree_actions(node: dict[str, Any]) -> str:
    items = []
    for act in node.get("actions") or []:
        label = (
            f"<span class=act>{escape(str(act.get('name', act.get('a'))))}</span> "
            f"<span class=note>{_stats(act)}</span>"
        )
        kids = act.get("obs") or []
        if not kids:
            items.append(f"<li>{label}</li>")
            continue
        inner = []
        for ob in kids:
            olabel = (
                f"<span class=obs>obs {escape(str(ob.get('name', ob.get('o'))))}</span> "
                f"<span class=note>{_stats({'n': ob.get('n', 0), **_bounds(ob.get('node'))})}"
                "</span>"
            )
            sub = _tree_actions(ob.get("node") or {})
            inner.append(
                f"<li><details class=branch><summary>{olabel}</summary><ul class=tree>{sub}"
                "</ul></details></li>"
                if sub
                else f"<li>{olabel}</li>"
            )
        if act.get("more_obs"):
            inner.append(f"<li class=note>{act['more_obs']} more observation(s)</li>")
        items.append(
            f"<li><details class=branch><summary>{label}</summary><ul class=tree>"
            f"{''.join(inner)}</ul></details></li>"
        )
    if node.get("more_actions"):
        items.append(f"<li class=note>{node['more_actions']} more action(s)</li>")
    return "".join(items)


def _bounds(node: Any) -> dict[str, Any]:
    if isinstance(node, dict) and "lower" in node:
        return {"lower": node["lower"], "upper": node["upper"]}
    return {}


def search_tree(tree: dict[str, Any]) -> str:
    """A recorded search (``solvers.tree_export``) as nested ``<details>``: action ->
    observation -> action ..., each with its visits and value (DESPOT: bounds too)."""
    root = tree.get("root") or {}
    workers = int(tree.get("workers", 1))
    what = "trials" if tree.get("planner") == "despot" else "visits"
    note = (
        f"search tree ({escape(str(tree.get('planner')))}): the {tree.get('top') or 'all'} "
        f"most visited branches per node, {tree.get('depth')} action level(s); n = {what}"
        + (", at an observation the scenarios" if what == "trials" else "")
        + (f"; worker 0's tree of {workers}" if workers > 1 else "")
        + f". Root: {_stats({'n': root.get('n', 0), **_bounds(root)})}"
    )
    return (
        f"<div class=search-tree><p class=note>{note}</p><ul class=tree>"
        f"{_tree_actions(root)}</ul></div>"
    )


def episode_section(tr: EpisodeTrace, anchor: str, title: str) -> str:
    steps = tr.steps
    ts = [int(s.get("t", i)) + 1 for i, s in enumerate(steps)]
    charts: list[str] = []
    fluents: list[str] = []
    for s in steps:
        fluents += [k for k in (s.get("belief") or {}) if k not in fluents]
    if fluents:
        series = [
            (k, ts, [float((s.get("belief") or {}).get(k, math.nan)) for s in steps])
            for k in fluents
        ]
        charts.append(
            _figure(
                svg.line_chart(series, "step", "P (belief)", y_range=(0.0, 1.0), step=True),
                "Belief marginals of the uncertain fluents after each step's update.",
            )
        )
    rewards = [s.get("reward") for s in steps]
    if steps and all(r is not None for r in rewards):
        acc, cum = 0.0, []
        for r in rewards:
            acc += float(r or 0.0)
            cum.append(acc)
        charts.append(
            _figure(
                svg.line_chart([("cumulative reward", ts, cum)], "step", "cumulative reward"),
                "Reward summed up to each step (undiscounted).",
            )
        )
    times = [float((s.get("planning") or {}).get("wall_time", math.nan)) for s in steps]
    if any(math.isfinite(t) for t in times):
        labels = [f"step {t}: {s.get('action')}" for t, s in zip(ts, steps, strict=True)]
        charts.append(
            _figure(
                svg.bar_chart(labels, times, "decision", "planning s"),
                "Planning time of each decision (seconds).",
            )
        )
    bel_head = "".join(f"<th>{escape(k)}</th>" for k in fluents)
    lines = []
    acc = 0.0
    for t, s in zip(ts, steps, strict=True):
        r = s.get("reward")
        acc += float(r) if r is not None else 0.0
        p = s.get("planning") or {}
        bel = "".join(f"<td class=num>{_fmt((s.get('belief') or {}).get(k))}</td>" for k in fluents)
        lines.append(
            f"<tr><td class=num>{t}</td><td>{escape(str(s.get('action')))}</td>"
            f"<td>{escape(str(s.get('observation') or s.get('status', '')))}</td>"
            f"<td class=num>{_fmt(r, 1)}</td><td class=num>{_fmt(acc, 1) if r is not None else ''}</td>"
            f"<td class=num>{_fmt(p.get('wall_time'), 4)}</td>"
            f"<td class=num>{p.get('simulations', '')}</td>{bel}</tr>"
        )
    for e in tr.events:
        lines.append(
            f"<tr><td class=num>{int(e.get('t', 0)) + 1}</td><td colspan=6 class=note>event: "
            f"{escape(str(e.get('event')))} {escape(str(e.get('detail', '')))}</td></tr>"
        )
    timeline = (
        "<div class=scroll><table><tr><th>step</th><th>action</th><th>observation</th>"
        "<th>reward</th><th>cumulative</th><th>planning s</th><th>simulations</th>"
        f"{bel_head}</tr>{''.join(lines)}</table></div>"
    )
    decisions = []
    for t, s in zip(ts, steps, strict=True):
        p = s.get("planning")
        if not p:
            continue
        decisions.append(
            f"<details class=decision><summary>step {t}: {escape(str(s.get('action')))} "
            f"<span class=note>({p.get('simulations', '?')} simulations, depth "
            f"{p.get('max_depth', '?')}, {p.get('tree_nodes', '?')} nodes"
            f"{', tree reused' if p.get('reused') else ''})</span></summary>"
            f"{_search(p, str(s.get('action')))}</details>"
        )
    search = (
        "<h4>Decisions: the root search (visits as bars, values Q)</h4>" + "".join(decisions)
        if decisions
        else ""
    )
    return (
        f'<details class=episode id="{anchor}"><summary>{escape(title)}</summary>'
        f"<div class=charts>{''.join(charts)}</div>{timeline}{search}</details>"
    )


def _episode_title(tr: EpisodeTrace) -> str:
    r = tr.row()
    ret = r["discounted_return"]
    money = f", discounted return {ret:+.1f}" if math.isfinite(ret) else ""
    return f"seed {r['seed']}: {r['reason']} after {r['steps']} steps{money}"


def evaluation_section(ev: Evaluation, idx: int, max_episodes: int) -> str:
    colour = svg.colour(idx)
    settings = "".join(
        f"<tr><th>{escape(k)}</th><td>{escape(_fmt(v))}</td></tr>" for k, v in ev.settings.items()
    )
    detailed = min(len(ev.traces), max_episodes)
    more = (
        f"<p class=note>{len(ev.traces) - detailed} more episode logs not shown in detail "
        f"(raise --max-episodes to show them).</p>"
        if len(ev.traces) > detailed
        else ""
    )
    eps = "".join(
        episode_section(tr, f"ev{idx}-ep{j}", _episode_title(tr))
        for j, tr in enumerate(ev.traces[:detailed])
        if tr.steps
    )
    p, lo, hi = ev.success_interval()
    return (
        f'<section class=evaluation id="ev{idx}"><h2><span class=swatch style="background:'
        f'{colour}"></span>{escape(ev.label)}</h2><p class=note>from {escape(ev.source)}: '
        f"{ev.episodes} episode(s), goal in {ev.successes} ({_fmt(p)}, 95% Wilson "
        f"[{_fmt(lo)}, {_fmt(hi)}])</p>"
        f"<details><summary>settings</summary><table>{settings}</table></details>"
        f"<h3>Episodes</h3>{_episode_rows(ev, idx, detailed)}{eps}{more}</section>"
    )


def render_html(
    evals: Sequence[Evaluation],
    title: str = "rospomdp report",
    max_episodes: int = 50,
    progress: Callable[[int, int], None] | None = None,
) -> str:
    """The whole page; ``max_episodes`` caps the episodes shown in detail per evaluation."""
    parts = [comparison(evals)] if evals else ["<p>no evaluations</p>"]
    for i, ev in enumerate(evals):
        parts.append(evaluation_section(ev, i, max_episodes))
        if progress is not None:
            progress(i + 1, len(evals))
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    n_eps = sum(ev.episodes for ev in evals)
    return (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{escape(title)}</title><style>{_CSS}</style></head><body>"
        f"<h1>{escape(title)}</h1><p class=note>{len(evals)} evaluation(s), {n_eps} episode(s); "
        f"written {stamp} by rospomdp report.</p>"
        '<p><button id="expand-all" type="button">expand all</button>'
        '<button id="collapse-all" type="button">collapse all</button></p>'
        f"{''.join(parts)}<script>{_JS}</script></body></html>"
    )
