"""Sweeps: every combination of models x planners x settings x seeds, run on a backend, into one
table (one row per episode with every setting), the episodes' logs and a report.

A sweep file (YAML)::

    models:                        # paths relative to the sweep file
      - {path: ../examples/armadillo, name: w1, world: 1}
      - {path: ../examples/armadillo, name: w2, world: 2}
      - {path: layout-7, seeds: [7]}  # a model with its own seeds (e.g. one layout per seed)
    planners: [pomcp]              # or {solver: pomcp, name: ..., <settings>}
    settings:                      # a list is a grid axis, a scalar is fixed for all runs
      sims: [2000, 20000]
      root_particles: 1000
    seeds: 20                      # 0..19; or {start: 100, count: 20}; or a list
    backend: local                 # or ray (address: ...); workers: 2
    output: armadillo-sweep        # folder, relative to the sweep file

A setting is a ``SolverConfig`` or ``PomcpConfig`` field (``sims`` and ``time`` stand for
``sims_per_move`` and ``time_per_move``; ``despot`` a mapping of ``DespotConfig`` fields), an
``EpisodeConfig`` field (``max_steps``, ``goal_belief``, ...; ``particles`` sets both),
``world`` or ``invalid_penalty``. ``record_search`` given to ``run_sweep`` (``sweep
--record-search N``) logs each decision's search tree without changing any configuration,
so it can be turned on for a resumed sweep.

Resuming: each finished episode is appended (fsynced) to ``results.jsonl`` in the output
folder as it arrives; a run of the same sweep skips the (configuration, seed) pairs found
there, so an interrupted sweep is continued, not redone. A configuration's id is a hash of
everything that defines it, so editing a setting makes new configurations rather than mixing
results.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import itertools
import json
import logging
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rospomdp.errors import RospomdpError, did_you_mean
from rospomdp.execution.backends import BACKENDS, EpisodeJob, ModelSpec, make_backend
from rospomdp.execution.log import EpisodeLog, read_log
from rospomdp.execution.loop import EpisodeConfig
from rospomdp.execution.stats import EPISODE_KEYS

log = logging.getLogger(__name__)

#: per-episode result columns, after the settings columns
RESULT_KEYS = EPISODE_KEYS
#: result columns that measure time, so differ between runs of the same seeds
TIMING_KEYS = ("mean_planning_time",)
#: the columns that name an episode's configuration, before its settings
_HEAD = ("config", "label", "model", "model_path", "planner", "solver")
_ALIASES = {"sims": "sims_per_move", "time": "time_per_move"}
_MODEL_KEYS = ("world", "invalid_penalty")


class SweepSpecError(RospomdpError):
    """The sweep file is unreadable or names something that does not exist."""


@dataclass(frozen=True)
class SweepModel:
    name: str
    path: str  # absolute
    given_path: str  # as written in the sweep file
    settings: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)
    #: the model's own seeds (instead of the sweep's), e.g. a layout generated per seed
    seeds: tuple[int, ...] | None = None


@dataclass(frozen=True)
class SweepPlanner:
    name: str
    solver: str
    settings: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)


@dataclass(frozen=True)
class SweepConfig:
    """One cell of the grid: a model, a planner and the settings in force."""

    id: str
    label: str
    model: SweepModel
    planner: SweepPlanner
    settings: dict[str, Any]

    def job(self, seed: int, log_path: str | None, cache_dir: str | None) -> EpisodeJob:
        from rospomdp.solvers.base import SolverConfig

        solver_fields = SolverConfig.setting_names()
        episode_fields = {f.name for f in dataclasses.fields(EpisodeConfig)}
        skw = {k: v for k, v in self.settings.items() if k in solver_fields}
        ekw = {k: v for k, v in self.settings.items() if k in episode_fields}
        if "sims_per_move" in skw and "time_per_move" not in skw:
            skw["time_per_move"] = None  # a simulation budget alone: deterministic plans
        scfg = SolverConfig.from_settings({**skw, "seed": seed})
        ecfg = EpisodeConfig(**{**ekw, "seed": seed})
        spec = ModelSpec(self.model.path, self.settings.get("invalid_penalty"), cache_dir)
        return EpisodeJob(
            spec, self.planner.solver, scfg, ecfg, self.settings.get("world"), log_path, self.id
        )


@dataclass(frozen=True)
class SweepSpec:
    source: str
    models: tuple[SweepModel, ...]
    planners: tuple[SweepPlanner, ...]
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    fixed: dict[str, Any]
    seeds: tuple[int, ...]
    output: str
    backend: str = "local"
    address: str | None = None
    workers: int | None = None
    cache_dir: str | None = None
    record_search: int = 0
    record_depth: int = 3

    def with_overrides(self, **kw: Any) -> SweepSpec:
        if "output" in kw:
            kw["output"] = os.path.abspath(kw["output"])
        return dataclasses.replace(self, **kw)

    def configs(self) -> list[SweepConfig]:
        axes = [k for k, _ in self.grid]
        out = []
        for model in self.models:
            for planner in self.planners:
                for point in itertools.product(*(vals for _, vals in self.grid)):
                    settings = {
                        **self.fixed,
                        **model.settings,
                        **planner.settings,
                        **dict(zip(axes, point, strict=True)),
                    }
                    out.append(_config(model, planner, settings, axes, self))
        return out


def _config(
    model: SweepModel,
    planner: SweepPlanner,
    settings: dict[str, Any],
    axes: list[str],
    spec: SweepSpec,
) -> SweepConfig:
    ident = json.dumps(
        {"model": model.given_path, "solver": planner.solver, "settings": settings},
        sort_keys=True,
        default=str,
    )
    digest = hashlib.sha1(ident.encode()).hexdigest()[:8]
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", f"{model.name}-{planner.name}")
    parts = [model.name] if len(spec.models) > 1 or not axes else []
    if len(spec.planners) > 1:
        parts.append(planner.name)
    parts += [f"{_short(k)}={settings[k]}" for k in axes]
    return SweepConfig(f"{slug}-{digest}", " ".join(parts) or model.name, model, planner, settings)


def _short(key: str) -> str:
    return {v: k for k, v in _ALIASES.items()}.get(key, key)


# ---- reading the sweep file -----------------------------------------------------------------
def _setting_names() -> set[str]:
    from rospomdp.solvers.base import SolverConfig

    names = set(SolverConfig.setting_names()) - {"seed"}
    names |= {f.name for f in dataclasses.fields(EpisodeConfig)} - {"seed"}
    return names | set(_MODEL_KEYS)


def _settings(raw: Any, where: str) -> dict[str, Any]:
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise SweepSpecError(f"{where}: expected a mapping of setting: value, got {raw!r}")
    names = _setting_names()
    out = {}
    for k, v in raw.items():
        key = _ALIASES.get(str(k), str(k))
        if key not in names:
            hint = did_you_mean(key, names | set(_ALIASES))
            raise SweepSpecError(
                f"{where}: unknown setting {k!r}"
                + (f" ({hint})" if hint else "")
                + "; expected a SolverConfig, PomcpConfig or EpisodeConfig field, sims, time, world or "
                "invalid_penalty"
            )
        out[key] = v
    return out


def load_sweep_spec(path: str | Path) -> SweepSpec:
    """Read and check a sweep file; paths in it are relative to its folder."""
    import yaml

    p = Path(path)
    try:
        raw = yaml.safe_load(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise SweepSpecError(f"{p}: cannot read the sweep file: {e.strerror}") from e
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        raise SweepSpecError(f"{p}{line}: not YAML: {getattr(e, 'problem', e)}") from e
    if not isinstance(raw, dict):
        raise SweepSpecError(f"{p}: expected a mapping with models, planners, settings, seeds")
    known = {"models", "planners", "settings", "seeds", "backend", "address", "workers",
             "output", "cache_dir"}  # fmt: skip
    for k in raw:
        if k not in known:
            hint = did_you_mean(str(k), known)
            raise SweepSpecError(
                f"{p}: unknown key {k!r}" + (f" ({hint})" if hint else "")
                + f"; expected some of {', '.join(sorted(known))}"
            )  # fmt: skip
    base = p.parent
    models = []
    for i, m in enumerate(raw.get("models") or []):
        m = {"path": m} if isinstance(m, str) else m
        if not isinstance(m, dict) or "path" not in m:
            raise SweepSpecError(f"{p}: models[{i}]: expected a path or {{path: ..., name: ...}}")
        given = str(m["path"])
        full = (base / given).resolve()
        if not full.exists():
            raise SweepSpecError(f"{p}: models[{i}]: {given} does not exist (relative to {base})")
        rest = {k: v for k, v in m.items() if k not in ("path", "name", "seeds")}
        models.append(
            SweepModel(
                str(m.get("name") or full.name),
                str(full),
                given,
                _settings(rest, f"{p}: models[{i}]"),
                _seeds(m["seeds"], p) if "seeds" in m else None,
            )  # fmt: skip
        )
    if not models:
        raise SweepSpecError(f"{p}: no models; add e.g. models: [../examples/armadillo]")
    from rospomdp.solvers import available_planners

    planners = []
    for i, pl in enumerate(raw.get("planners") or ["pomcp"]):
        pl = {"solver": pl} if isinstance(pl, str) else pl
        if not isinstance(pl, dict) or "solver" not in pl:
            raise SweepSpecError(f"{p}: planners[{i}]: expected a name or {{solver: ..., ...}}")
        solver = str(pl["solver"])
        if solver not in available_planners():
            hint = did_you_mean(solver, available_planners())
            raise SweepSpecError(
                f"{p}: planners[{i}]: unknown planner {solver!r}"
                + (f" ({hint})" if hint else "")
                + f"; expected one of {', '.join(available_planners())}"
            )
        rest = {k: v for k, v in pl.items() if k not in ("solver", "name")}
        planners.append(
            SweepPlanner(
                str(pl.get("name") or solver), solver, _settings(rest, f"{p}: planners[{i}]")
            )
        )
    settings = _settings(raw.get("settings"), f"{p}: settings")
    grid = tuple((k, tuple(v)) for k, v in settings.items() if isinstance(v, list))
    fixed = {k: v for k, v in settings.items() if not isinstance(v, list)}
    for k, vals in grid:
        if not vals:
            raise SweepSpecError(
                f"{p}: settings: {_short(k)} is an empty list; give at least one value"
            )
    seeds = _seeds(raw.get("seeds", 10), p)
    backend = str(raw.get("backend", "local"))
    if backend not in BACKENDS:
        raise SweepSpecError(f"{p}: backend {backend!r}; expected one of {', '.join(BACKENDS)}")
    spec = SweepSpec(
        str(p),
        tuple(models),
        tuple(planners),
        grid,
        fixed,
        seeds,
        str((base / str(raw.get("output") or p.stem)).resolve()),
        backend,
        raw.get("address"),
        raw.get("workers"),
        raw.get("cache_dir"),
    )
    for c in spec.configs():  # every combination must make a valid planner configuration
        try:
            c.job(0, None, None)
        except RospomdpError as e:
            raise SweepSpecError(f"{p}: configuration {c.label!r}: {e}") from e
        except TypeError as e:
            raise SweepSpecError(f"{p}: configuration {c.label!r}: {e}") from e
    return spec


def _seeds(raw: Any, p: Path) -> tuple[int, ...]:
    if isinstance(raw, bool):
        raise SweepSpecError(f"{p}: seeds: expected a count, {{start, count}} or a list")
    if isinstance(raw, int):
        return tuple(range(raw))
    if isinstance(raw, dict) and set(raw) <= {"start", "count"} and "count" in raw:
        start = int(raw.get("start", 0))
        return tuple(range(start, start + int(raw["count"])))
    if isinstance(raw, list) and all(isinstance(s, int) and not isinstance(s, bool) for s in raw):
        return tuple(raw)
    raise SweepSpecError(
        f"{p}: seeds: {raw!r}; expected a count, {{start, count}} or a list of ints"
    )


# ---- running --------------------------------------------------------------------------------
@dataclass
class SweepResult:
    total: int
    ran: int
    skipped: int
    wall_time: float
    rows: list[dict[str, Any]]
    csv: Path | None = None
    json: Path | None = None
    report: Path | None = None

    def as_dict(self) -> dict[str, Any]:
        return {
            "total": self.total,
            "ran": self.ran,
            "skipped": self.skipped,
            "wall_time": self.wall_time,
            "csv": str(self.csv) if self.csv else None,
            "json": str(self.json) if self.json else None,
            "report": str(self.report) if self.report else None,
        }


def _row(c: SweepConfig, res: dict[str, Any], columns: list[str]) -> dict[str, Any]:
    row: dict[str, Any] = {
        "config": c.id,
        "label": c.label,
        "model": c.model.name,
        "model_path": c.model.given_path,
        "planner": c.planner.name,
        "solver": c.planner.solver,
    }
    for k in columns:
        row[_short(k)] = c.settings.get(k)
    for k in RESULT_KEYS:
        row[k] = res[k]
    row["settings"] = {"model": c.model.name, "planner": c.planner.name, **{
        _short(k): v for k, v in c.settings.items()}}  # fmt: skip
    return row


def _done_rows(path: Path) -> dict[tuple[str, int], dict[str, Any]]:
    if not path.exists():
        return {}
    out = {}
    for r in read_log(path)[1:]:
        if r.get("type") == "row":
            r = {k: v for k, v in r.items() if k != "type"}
            out[(r["config"], int(r["seed"]))] = r
    return out


def run_sweep(
    spec: SweepSpec,
    progress: Callable[[int, int, dict[str, Any] | None], None] | None = None,
    report: bool = True,
) -> SweepResult:
    """Run the sweep's missing episodes; write results.csv/json (and report.html) in full."""
    from rospomdp.execution.session import compile_path

    out = Path(spec.output)
    out.mkdir(parents=True, exist_ok=True)
    configs = spec.configs()
    columns: list[str] = []
    for c in configs:
        columns += [k for k in c.settings if k not in columns]
    by_id = {c.id: c for c in configs}
    progress_path = out / "results.jsonl"
    seeds = {c.id: c.model.seeds if c.model.seeds is not None else spec.seeds for c in configs}
    done = {
        k: v for k, v in _done_rows(progress_path).items() if k[0] in by_id and k[1] in seeds[k[0]]
    }
    todo = [(c, s) for c in configs for s in seeds[c.id] if (c.id, s) not in done]
    total = sum(len(v) for v in seeds.values())
    skipped = total - len(todo)
    if skipped:
        log.info("%s: %d of %d episodes already done; running %d", out, skipped, total, len(todo))
    if progress is not None:
        progress(skipped, total, None)
    t0 = time.perf_counter()
    if todo:
        for m in dict.fromkeys((c.model.path, c.settings.get("invalid_penalty")) for c, _ in todo):
            compile_path(m[0], m[1], spec.cache_dir)  # once here: workers load from the cache
        jobs = [
            c.job(s, str(out / "logs" / c.id / f"episode-{s}.jsonl"), spec.cache_dir)
            for c, s in todo
        ]
        if spec.record_search > 0:  # logging only: the configurations stay the same
            n, d = spec.record_search, spec.record_depth
            jobs = [
                dataclasses.replace(
                    j, config=dataclasses.replace(j.config, record_search=n, record_depth=d)
                )
                for j in jobs
            ]
        sink = EpisodeLog(progress_path, append=progress_path.exists())
        if not progress_path.exists() or progress_path.stat().st_size == 0:
            sink.write({"type": "header", "kind": "sweep", "version": 1, "source": spec.source})
        runner = make_backend(spec.backend, spec.workers, spec.address)
        try:
            with sink:
                for job, res in runner.run(jobs):
                    row = _row(by_id[job.tag], res, columns)
                    sink.write({"type": "row", **row})
                    done[(job.tag, job.seed)] = row
                    if progress is not None:
                        progress(len(done), total, row)
        finally:
            runner.close()
    order = {c.id: i for i, c in enumerate(configs)}
    cols = [*_HEAD, *dict.fromkeys(_short(k) for k in columns), *RESULT_KEYS]
    rows = [
        {**{k: r.get(k) for k in cols}, "settings": r["settings"]}
        for r in sorted(done.values(), key=lambda r: (order[r["config"]], r["seed"]))
    ]
    result = SweepResult(total, len(todo), skipped, time.perf_counter() - t0, rows)
    result.json = out / "results.json"
    result.json.write_text(
        json.dumps({"sweep": spec.source, "rows": rows}, indent=1, default=_jsonable) + "\n",
        encoding="utf-8",
    )
    result.csv = out / "results.csv"
    write_csv(rows, result.csv, cols)
    if report:
        from rospomdp.report import write_report

        result.report = write_report(
            [out], out / "report.html", title=f"sweep {Path(spec.source).stem}"
        )
    return result


def _jsonable(x: Any) -> Any:
    return str(x)


def write_csv(rows: list[dict[str, Any]], path: Path, cols: list[str]) -> None:
    """One line per episode: the configuration, every setting, then the results."""
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
