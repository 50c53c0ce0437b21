"""Where seeded episodes run: local processes or Ray tasks, with the same results.

An ``EpisodeJob`` is everything one episode needs (model path, planner, settings, seed, log
path); ``run_job`` runs it in whatever process it lands in, compiling each model once per
process (from the on-disk cache). Both backends run the same ``run_job``, and every random
choice of an episode comes from its seed, so a job gives the same episode on either backend
and in any order (with a simulation budget; a seconds budget depends on the machine's speed).

``LocalBackend`` is a pool of spawned processes on this machine. ``RayBackend`` submits each
job as a Ray task to a local Ray (started for the run, ``workers`` CPUs) or to the cluster at
``address``; there the model files and the log folder must be at the same paths on every node
(a shared file system), and rospomdp installed in the nodes' Python. Ray is an optional extra
(``pip install -e ".[ray]"``); without it, asking for this backend raises ``BackendError``
saying so. Ray never phones home here: usage stats and the dashboard are off, and a local Ray
listens on the loopback address only.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, replace
from multiprocessing import get_context
from typing import TYPE_CHECKING, Any

from rospomdp.errors import RospomdpError

if TYPE_CHECKING:  # the loop imports numba; listing the backends must not
    from rospomdp.execution.loop import EpisodeConfig

log = logging.getLogger(__name__)

BACKENDS = ("local", "ray")

RAY_HINT = 'install it with: pip install -e ".[ray]" (or: pip install "ray>=2.9")'


class BackendError(RospomdpError):
    """The requested backend cannot run here (Ray missing, cluster unreachable, bad name)."""


@dataclass(frozen=True)
class ModelSpec:
    """How to load one model: its path (absolute, so any worker finds it) and options."""

    path: str
    invalid_penalty: float | None = None
    cache_dir: str | None = None


@dataclass(frozen=True)
class EpisodeJob:
    """One seeded episode. ``tag`` is the caller's (e.g. a sweep configuration id)."""

    model: ModelSpec
    solver: str
    solver_config: Any
    config: EpisodeConfig
    world: int | None = None
    log_path: str | None = None
    tag: str = ""

    @property
    def seed(self) -> int:
        return self.config.seed


#: compiled models of this process, by spec (a worker runs many jobs of few models)
_COMPILED: dict[ModelSpec, Any] = {}


def compiled_model(spec: ModelSpec) -> Any:
    if spec not in _COMPILED:
        os.environ.setdefault("NUMBA_NUM_THREADS", "1")
        from rospomdp.execution.session import compile_path

        _COMPILED[spec] = compile_path(spec.path, spec.invalid_penalty, spec.cache_dir)
    return _COMPILED[spec]


def run_job(job: EpisodeJob) -> dict[str, Any]:
    """Run one episode; returns its row (seed, goal, returns, steps, actions, observations)."""
    from rospomdp.execution.session import run_one

    compiled = compiled_model(job.model)
    scfg = replace(job.solver_config, seed=job.seed)
    if job.log_path:
        os.makedirs(os.path.dirname(job.log_path) or ".", exist_ok=True)
    r = run_one(compiled, job.solver, scfg, job.config, world=job.world, log_path=job.log_path)
    pt = r.planning_times
    return {
        "seed": job.seed,
        "reached_goal": r.reached_goal,
        "discounted_return": r.discounted_return,
        "total_reward": r.total_reward,
        "steps": r.steps,
        "reason": r.reason,
        "mean_planning_time": sum(pt) / len(pt) if pt else 0.0,
        "actions": [rec.action for rec in r.records],
        "observations": [rec.observation for rec in r.records],
    }


def _init_worker(specs: tuple[ModelSpec, ...]) -> None:
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    for s in specs:
        compiled_model(s)


class LocalBackend:
    """Spawned processes on this machine (one model compile each, from the disk cache)."""

    name = "local"

    def __init__(self, workers: int | None = None):
        self.workers = max(1, workers or (os.cpu_count() or 1))

    def run(self, jobs: Sequence[EpisodeJob]) -> Iterator[tuple[EpisodeJob, dict[str, Any]]]:
        """Yields (job, row) as episodes finish, in any order."""
        if not jobs:
            return
        specs = tuple(dict.fromkeys(j.model for j in jobs))
        with ProcessPoolExecutor(
            min(self.workers, len(jobs)),
            mp_context=get_context("spawn"),
            initializer=_init_worker,
            initargs=(specs,),
        ) as pool:
            futs: dict[Future[dict[str, Any]], EpisodeJob] = {
                pool.submit(run_job, j): j for j in jobs
            }
            try:
                pending = set(futs)
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in done:
                        yield futs[f], f.result()
            finally:
                for f in futs:
                    f.cancel()

    def close(self) -> None:
        pass


def _import_ray(local: bool) -> Any:
    """Import Ray; for a local Ray, first tell it to bind every service to the loopback address
    (Ray reads this when imported; it otherwise advertises the machine's network address)."""
    if local:
        os.environ.update(LOCAL_RAY_ENV)
    try:
        import ray
    except ImportError as e:
        raise BackendError(f"--backend ray needs Ray, which is not installed; {RAY_HINT}") from e
    return ray


#: a Ray on this machine only: every service on 127.0.0.1 (``ray._private.ray_constants``)
LOCAL_RAY_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """Fail fast on a ``HOST:PORT`` that does not answer: Ray itself retries for minutes."""
    host, sep, port = address.rpartition(":")
    if not sep or "://" in address or not port.isdigit():
        return  # "auto", "ray://..." and the like: Ray's own resolution
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as e:
        raise BackendError(
            f"no Ray cluster answers at {address} ({e.strerror or e}); start one with "
            "`ray start --head` there, or leave out --address for a local Ray"
        ) from e


def ray_env() -> dict[str, str]:
    """Environment that keeps Ray off the network (no usage stats) and numba single-threaded."""
    return {"RAY_USAGE_STATS_ENABLED": "0", "NUMBA_NUM_THREADS": "1"}


class RayBackend:
    """Each job a Ray task: on a local Ray with ``workers`` CPUs, or the cluster at ``address``.

    A Ray already initialised in this process (e.g. by the caller) is used as it is and left
    running; one started here is shut down by ``close``.
    """

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None):
        if address is not None:
            _check_reachable(address)
        ray = _import_ray(local=address is None)
        self.ray = ray
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # read by ray.init
        self.owned = not ray.is_initialized()
        if self.owned:
            kw: dict[str, Any] = {
                "include_dashboard": False,
                "logging_level": logging.WARNING,
                "log_to_driver": False,
                "runtime_env": {"env_vars": ray_env()},
            }
            if address is None:
                kw["num_cpus"] = max(1, workers or (os.cpu_count() or 1))
            try:
                ray.init(address=address, **kw)
            except (ConnectionError, RuntimeError, ValueError) as e:
                where = f"the Ray cluster at {address}" if address else "a local Ray"
                raise BackendError(f"cannot start or reach {where}: {e}") from e
        self._task = ray.remote(num_cpus=1, max_retries=0)(run_job)

    def run(self, jobs: Sequence[EpisodeJob]) -> Iterator[tuple[EpisodeJob, dict[str, Any]]]:
        """Yields (job, row) as tasks finish; pending tasks are cancelled if the caller stops."""
        ray = self.ray
        refs = {self._task.remote(j): j for j in jobs}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    yield refs[ref], ray.get(ref)
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self.owned and self.ray.is_initialized():
            self.ray.shutdown()


def make_backend(
    name: str = "local", workers: int | None = None, address: str | None = None
) -> LocalBackend | RayBackend:
    if name == "local":
        if address is not None:
            raise BackendError("--address is for --backend ray; the local backend has none")
        return LocalBackend(workers)
    if name == "ray":
        return RayBackend(address, workers)
    raise BackendError(f"unknown backend {name!r}; expected one of {', '.join(BACKENDS)}")
