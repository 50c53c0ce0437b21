"""``learn(model, logs)``: estimated probabilities and runtimes, and the learned model written
as a model of the same kind (``write_learned``).

The output model differs from the input only in the literals it learned: a PLP folder is
copied byte for byte and each learned value is written over its literal's text in place (the
XML is never re-serialised); an RDDL model likewise gets only its probability literals
replaced. The input is never overwritten.
"""

from __future__ import annotations

import json
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rospomdp.errors import SourceRef
from rospomdp.execution.world import Runtime, outcome_of, runtimes_of_docs
from rospomdp.learn.estimate import build_trellis, credible, em, initial_support
from rospomdp.learn.logs import EpisodeData, Problem, read_episodes
from rospomdp.learn.outcomes import LearnError, Outcomes
from rospomdp.learn.params import ParamSet, find_params
from rospomdp.learn.runtimes import fit_with_interval

#: how learned values are written into the model's text
DIGITS = 4
#: a runtime distribution is refitted from at least this many logged durations
MIN_DURATIONS = 10


@dataclass
class LearnResult:
    """Everything ``rospomdp learn`` reports; ``as_dict`` is its JSON."""

    model: str
    kind: str
    model_hash: str
    prior_strength: float
    params: list[dict[str, Any]]
    runtimes: list[dict[str, Any]]
    not_learned: list[dict[str, str]]
    problems: list[Problem]
    episodes: list[str]
    log_likelihood: float
    iterations: int
    converged: bool
    #: (file, line, anchor element, value text) edits that ``write_learned`` applies
    edits: list[tuple[str, int, str, str, float, float]] = field(default_factory=list)
    #: RDDL: (file, start offset, end offset, new text) and the files to copy
    text_edits: list[tuple[str, int, int, str]] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)
    #: episodes smoothed over a cut state set (``max_states``), with how much was dropped
    approximations: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {
            "model": self.model,
            "kind": self.kind,
            "model_hash": self.model_hash,
            "prior_strength": self.prior_strength,
            "episodes_used": len(self.episodes),
            "episodes": self.episodes,
            "skipped": [{"file": p.file, "line": p.line, "problem": p.what} for p in self.problems],
            "log_likelihood": self.log_likelihood,
            "em_iterations": self.iterations,
            "em_converged": self.converged,
            "parameters": self.params,
            "runtimes": self.runtimes,
            "not_learned": self.not_learned,
            "approximations": self.approximations,
        }

    def values(self) -> dict[str, float]:
        """``parameter name -> new value`` (probabilities and runtime parameters)."""
        out = {p["parameter"]: p["new"] for p in self.params}
        out.update({r["parameter"]: r["new"] for r in self.runtimes})
        return out


def learn(
    model_path: str | Path,
    logs: list[str | Path],
    prior_strength: float = 10.0,
    accepted_hashes: set[str] | None = None,
    invalid_penalty: float | None = None,
    max_states: int = 20000,
    cache_dir: str | None = None,
) -> LearnResult:
    """Estimate ``model_path``'s probabilities (and PLP runtimes) from episode logs."""
    from rospomdp.compile import compile_model
    from rospomdp.io.loader import load_model, model_kind
    from rospomdp.model.check import check_model

    if prior_strength <= 0:
        raise LearnError(f"--prior-strength must be > 0, got {prior_strength:g}")
    kind = model_kind(model_path)
    docs = None
    if kind == "plp":
        from rospomdp.io.plp import read_plp_folder_full

        folder = read_plp_folder_full(model_path, invalid_penalty)
        model = folder.model
        docs = folder.documents
    else:
        opts: dict[str, object] = {}
        if invalid_penalty is not None:
            opts["invalid_penalty"] = invalid_penalty
        model = load_model(model_path, **opts)
    assert model is not None
    check_model(model)
    compiled = compile_model(model, cache_dir=cache_dir)
    ps = find_params(model, docs)
    episodes, problems = read_episodes(list(logs), compiled, accepted_hashes)
    outcomes = Outcomes(model, ps)
    init = initial_support(model)
    trellises, used = [], []
    pruned: list[str] = []
    for ep in episodes:
        tr = build_trellis(ep, compiled, outcomes, init, max_states)
        if isinstance(tr, Problem):
            problems.append(tr)
            continue
        trellises.append(tr)
        used.append(ep)
        if tr.pruned_steps:
            pruned.append(
                f"{ep.file}: {tr.pruned_steps} step(s) kept only the {max_states} most probable "
                f"hidden states (dropped probability {tr.pruned_mass:.2g})"
            )
    if not trellises:
        detail = "; ".join(str(p) for p in problems[:3])
        raise LearnError(
            f"no usable episode log among {len(logs)} path(s)" + (f": {detail}" if detail else "")
        )
    fit = em(trellises, ps, prior_strength)
    result = LearnResult(
        str(model_path),
        kind,
        compiled.model_hash,
        prior_strength,
        _param_rows(ps, fit, used),
        [],
        [{"parameter": n, "why": w} for n, w in ps.not_learned],
        problems,
        [ep.file for ep in used],
        fit.log_likelihood,
        fit.iterations,
        fit.converged,
    )
    result.approximations = pruned
    offsets = ps.offsets
    for pid, p in enumerate(ps.params):
        mean = fit.posterior[offsets[pid] : offsets[pid] + len(p.categories)]
        mean = mean / mean.sum()
        v = float(mean[p.edit.category]) if p.edit is not None else 0.0
        if p.edit is not None and float(_fmt(v)) != p.values[p.edit.category]:
            result.edits.append(
                (p.edit.file, p.edit.line, "probability", _fmt(v), p.values[p.edit.category], v)
            )
    if docs is not None:
        declared = runtimes_of_docs(docs)
        kinds = {n: dict(a.meta).get("plp", "") for n, a in model.actions.items()}
        result.runtimes, rt_edits = _runtime_rows(declared, kinds, used)
        result.edits.extend(rt_edits)
    else:
        from rospomdp.learn.rddl_text import rddl_edits

        means = []
        for pid, p in enumerate(ps.params):
            mean = fit.posterior[offsets[pid] : offsets[pid] + len(p.categories)]
            means.append(mean / mean.sum())
        result.text_edits, unwritten = rddl_edits(model, ps, means, _fmt)
        result.sources = [str(s) for s in model.sources]
        result.not_learned += [{"parameter": n, "why": f"not written: {w}"} for n, w in unwritten]
    return result


def _fmt(v: float) -> str:
    return f"{v:.{DIGITS}g}" if abs(v) >= 1e-4 or v == 0 else f"{v:.3e}"


def _param_rows(ps: ParamSet, fit: Any, used: list[EpisodeData]) -> list[dict[str, Any]]:
    rows = []
    offsets = ps.offsets
    for pid, p in enumerate(ps.params):
        sl = slice(offsets[pid], offsets[pid] + len(p.categories))
        alpha = fit.posterior[sl]
        mean = alpha / alpha.sum()
        events = float(fit.expected[sl].sum())
        per_ep = fit.per_episode[:, sl].sum(axis=1)
        eps = [used[i].file for i in np.flatnonzero(per_ep > 1e-9)]
        cats = [p.shown] if len(p.categories) == 2 else range(len(p.categories))
        for k in cats:
            lo, hi = credible(alpha, k)
            name = p.name if len(p.categories) == 2 else f"{p.name} = {p.categories[k]}"
            exercised = events > 1e-9
            rows.append(
                {
                    "parameter": name,
                    "category": p.categories[k],
                    "old": p.values[k],
                    "new": float(mean[k]),
                    "ci95": [lo, hi],
                    "events": round(events, 3),
                    "counts": {
                        c: round(float(x), 3)
                        for c, x in zip(p.categories, fit.expected[sl], strict=True)
                    },
                    "episodes": len(eps),
                    "episode_files": eps,
                    "exercised": exercised,
                    "source": str(p.src) if p.src else "",
                    "note": p.note
                    or ("" if exercised else "not exercised by the logs: keeps its prior"),
                }
            )
    return rows


def _runtime_rows(
    declared: dict[tuple[str, str], Runtime], kinds: dict[str, str], used: list[EpisodeData]
) -> tuple[list[dict[str, Any]], list[tuple[str, int, str, str, float, float]]]:
    samples: dict[tuple[str, str], list[float]] = {}
    files: dict[tuple[str, str], set[str]] = {}
    for ep in used:
        for st in ep.steps:
            outcome = outcome_of(kinds.get(st.schema, ""), st.symbol)
            if outcome is None or st.duration is None:
                continue
            samples.setdefault((st.schema, outcome), []).append(float(st.duration))
            files.setdefault((st.schema, outcome), set()).add(ep.file)
    rows, edits = [], []
    for key, rt in sorted(declared.items()):
        x = np.array(samples.get(key, []))
        if rt.family in ("gamma", "exp"):
            x = x[x > 0]
        base = f"{rt.plp}.runtime_given_{rt.outcome}"
        few = f"{len(x)} logged duration(s), fewer than {MIN_DURATIONS}"
        why = rt.fixed_reason or ("" if len(x) >= MIN_DURATIONS else few)
        if why:
            for tag, v in rt.params or (("?", float("nan")),):
                rows.append(_rt_row(f"{base}.{rt.family}.{tag}", rt, v, v, (v, v), len(x), why))
            continue
        est, ci = fit_with_interval(rt.family, x)
        for (tag, old), new, (lo, hi) in zip(rt.params, est, ci, strict=True):
            rows.append(_rt_row(f"{base}.{rt.family}.{tag}", rt, old, new, (lo, hi), len(x), ""))
            if rt.src is not None and float(_fmt(new)) != old:
                edits.append((rt.src.file, rt.src.line or 1, tag, _fmt(new), old, new))
        rows[-1]["episodes"] = len(files.get(key, ()))
    return rows, edits


def _rt_row(
    name: str, rt: Runtime, old: float, new: float, ci: tuple[float, float], n: int, why: str
) -> dict[str, Any]:
    return {
        "parameter": name,
        "family": rt.family,
        "old": old,
        "new": new,
        "ci95": list(ci),
        "events": n,
        "source": str(rt.src) if rt.src else "",
        "note": f"kept: {why}" if why else "",
    }


# ---- writing the learned model ------------------------------------------------------------
def write_learned(result: LearnResult, out_dir: str | Path) -> list[Path]:
    """Write the learned model to ``out_dir`` (must not exist or be empty; never the input)."""
    src = Path(result.model)
    out = Path(out_dir)
    if out.exists() and any(out.iterdir()):
        raise LearnError(f"{out}: the output folder exists and is not empty; name a new one")
    src_dir = src if src.is_dir() else src.parent
    if out.resolve() == src_dir.resolve() or src_dir.resolve() in out.resolve().parents:
        raise LearnError(f"{out}: the output must be outside the input model's folder")
    if result.kind == "plp":
        shutil.copytree(src_dir, out, dirs_exist_ok=True)
        by_file: dict[str, list[tuple[int, str, str, float]]] = {}
        for file, line, tag, text, old, _new in result.edits:
            by_file.setdefault(file, []).append((line, tag, text, old))
        written = []
        for file, edits in sorted(by_file.items()):
            target = out / Path(file).resolve().relative_to(src_dir.resolve())
            data = target.read_bytes().decode("utf-8")
            for line, tag, text, old in sorted(edits, reverse=True):
                data = _edit_value(data, SourceRef(file, line), tag, text, old)
            target.write_bytes(data.encode("utf-8"))
            written.append(target)
    else:
        from rospomdp.learn.rddl_text import apply_edits

        out.mkdir(parents=True, exist_ok=True)
        written = apply_edits(result.sources, result.text_edits, out)
    report = out / "learn-report.json"
    report.write_text(json.dumps(result.as_dict(), indent=2) + "\n", encoding="utf-8")
    return [*written, report]


def _edit_value(text: str, where: SourceRef, tag: str, value: str, old: float) -> str:
    """``text`` with the ``value`` attribute of the first ``<tag>`` from ``where.line`` on set
    to ``value`` (checked to hold ``old`` now)."""
    starts = [0] + [nl.end() for nl in re.finditer("\n", text)]
    pos = starts[min((where.line or 1) - 1, len(starts) - 1)]
    m: re.Match[str] | None = re.compile(
        r"<" + re.escape(tag) + r"(?=[\s/>])[^>]*?\bvalue\s*=\s*([\"'])(.*?)\1"
    ).search(text, pos)
    if m is None:
        raise LearnError(f"{where}: no <{tag} value=...> found to write the learned value into")
    try:
        now = float(m.group(2))
    except ValueError as e:
        raise LearnError(f"{where}: <{tag} value={m.group(2)!r}> is not a number") from e
    if abs(now - old) > 1e-9 * max(1.0, abs(old)):
        raise LearnError(
            f'{where}: expected <{tag} value="{old:g}"> but found {m.group(2)!r}; '
            "was the model edited while learning?"
        )
    return text[: m.start(2)] + value + text[m.end(2) :]
