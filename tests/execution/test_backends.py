"""Episodes on Ray give exactly the local backend's results, and a sweep killed half way on Ray
resumes without redoing finished episodes to the same table as the local backend.

One local Ray (2 CPUs, dashboard and usage stats off) is started for the whole module; the
sweep under test runs in a subprocess connected to it with ``--address``, so killing that
subprocess is a real interrupted sweep.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from rospomdp.cli import main
from rospomdp.execution.backends import LOCAL_RAY_ENV, BackendError, make_backend, ray_env
from rospomdp.execution.loop import EpisodeConfig
from rospomdp.execution.session import evaluate
from rospomdp.execution.sweep import TIMING_KEYS
from rospomdp.solvers.base import PomcpConfig, SolverConfig

ROOT = Path(__file__).resolve().parents[2]
ARMADILLO = str(ROOT / "examples" / "armadillo")
ARMADILLO_RDDL = str(ROOT / "examples" / "armadillo-rddl")


@pytest.fixture(scope="module")
def ray_address() -> Iterator[str]:
    saved = dict(os.environ)
    os.environ.update({"RAY_USAGE_STATS_ENABLED": "0", **LOCAL_RAY_ENV})  # before importing ray
    ray = pytest.importorskip(
        "ray", reason='the ray extra is not installed (pip install -e ".[ray]")'
    )
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": ray_env()},
    )
    try:
        address = ray.get_runtime_context().gcs_address
        assert address.startswith("127.0.0.1:")  # nothing listens beyond this machine
        yield address
    finally:
        ray.shutdown()
        os.environ.clear()
        os.environ.update(saved)


def _deterministic(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without the columns that measure time (they differ between any two runs)."""
    return [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in rows]


def test_ray_gives_the_local_backends_episodes(ray_address: str) -> None:
    scfg = SolverConfig(
        sims_per_move=500, time_per_move=None, pomcp=PomcpConfig(rollout="random-legal")
    )
    ecfg = EpisodeConfig(seed=3, max_steps=15)
    local = evaluate(ARMADILLO, 6, "pomcp", scfg, ecfg, world=2, workers=2)
    on_ray = evaluate(ARMADILLO, 6, "pomcp", scfg, ecfg, world=2, workers=2, backend="ray")
    assert [r["seed"] for r in on_ray.results] == list(range(3, 9))
    assert _deterministic(on_ray.results) == _deterministic(local.results)
    # not a trivial agreement: the seeds gave different episodes
    assert len({tuple(r["observations"]) for r in local.results}) > 1
    assert on_ray.discounted == local.discounted


SWEEP = """
models:
  - {{path: {plp}, name: plp, world: 1}}
  - {{path: {rddl}, name: rddl, world: 1}}
planners: [pomcp]
settings:
  sims: [300, 600]
  rollout: random-legal
  max_steps: 15
seeds: 10
workers: 2
"""


def _sweep(spec: Path, out: Path, *extra: str) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "rospomdp.cli", "sweep", str(spec), "-o", str(out), "--json"]
    return subprocess.Popen(
        [*cmd, *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env={**os.environ, **ray_env(), **LOCAL_RAY_ENV},
    )


def _rows(path: Path) -> int:
    if not path.exists():
        return 0
    return sum('"type": "row"' in line for line in path.read_text().splitlines())


@pytest.mark.slow
def test_sweep_killed_half_way_on_ray_resumes_to_the_local_table(
    ray_address: str, tmp_path: Path
) -> None:
    spec = tmp_path / "sweep.yaml"
    spec.write_text(SWEEP.format(plp=ARMADILLO, rddl=ARMADILLO_RDDL))
    on_ray, local = tmp_path / "ray", tmp_path / "local"
    proc = _sweep(spec, on_ray, "--backend", "ray", "--address", ray_address)
    progress = on_ray / "results.jsonl"
    deadline = time.monotonic() + 300
    while _rows(progress) < 20:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the sweep made no progress"
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(30)
    finished = _rows(progress)
    assert 20 <= finished < 40, "the sweep ended before it could be interrupted"
    assert not (on_ray / "results.csv").exists()

    resumed = _sweep(spec, on_ray, "--backend", "ray", "--address", ray_address)
    out, err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, err
    totals = json.loads(out)
    assert totals["total"] == 40 and totals["skipped"] == finished
    assert totals["ran"] == 40 - finished

    assert main(["sweep", str(spec), "-o", str(local), "--no-report", "--json"]) == 0
    ray_rows = json.loads((on_ray / "results.json").read_text())["rows"]
    local_rows = json.loads((local / "results.json").read_text())["rows"]
    assert len(ray_rows) == len(local_rows) == 40
    assert _deterministic(ray_rows) == _deterministic(local_rows)
    assert {(r["model"], r["sims"]) for r in ray_rows} == {
        (m, s) for m in ("plp", "rddl") for s in (300, 600)
    }
    # the CSV tables agree row for row too (every column but the timing one)
    ray_csv = (on_ray / "results.csv").read_text().splitlines()
    local_csv = (local / "results.csv").read_text().splitlines()
    col = ray_csv[0].split(",").index("mean_planning_time")

    def strip(lines: list[str]) -> list[str]:
        return [",".join(c for i, c in enumerate(x.split(",")) if i != col) for x in lines]

    assert strip(ray_csv) == strip(local_csv)
    # and the interrupted sweep's report was written from its logs
    assert (on_ray / "report.html").stat().st_size > 10_000
    assert len(list((on_ray / "logs").rglob("episode-*.jsonl"))) == 40


def test_ray_missing_says_how_to_get_it(monkeypatch: pytest.MonkeyPatch, capsys: Any) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # what `import ray` sees without the extra
    with pytest.raises(BackendError, match=r'pip install -e "\.\[ray\]"'):
        make_backend("ray")
    code = main(["eval", ARMADILLO, "--episodes", "1", "--sims", "10", "--backend", "ray"])
    assert code == 2
    assert 'pip install -e ".[ray]"' in capsys.readouterr().err


def test_unreachable_cluster_fails_fast() -> None:
    pytest.importorskip("ray")
    import socket

    with socket.socket() as s:  # a loopback port that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(BackendError, match=f"no Ray cluster answers at 127.0.0.1:{port}"):
        make_backend("ray", address=f"127.0.0.1:{port}")


def test_backend_arguments_are_checked() -> None:
    with pytest.raises(BackendError, match="--address is for --backend ray"):
        make_backend("local", address="127.0.0.1:6379")
    with pytest.raises(BackendError, match="unknown backend 'dask'"):
        make_backend("dask")
