"""The compiled simulators replay recorded outcomes: same seeds, same samples.

``data/golden_steps.json`` holds, per model, seeded walks of the compiled ``init``/``legal``/
``step`` (observation id, reward, done, a CRC of the next state and of the legal-action
vector at each step), recorded from the code generator before it was restructured (run with that tree's
sources first on ``PYTHONPATH``). Any change
of the generated code that changes a sample fails here. Re-record only for an intended change
of the generated samplers:

    .venv/bin/python -m tests.compile.test_golden --record
"""

from __future__ import annotations

import json
import math
import sys
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rospomdp.compile import CompiledModel, compile_model
from rospomdp.compile.rng import seed_stream

DATA = Path(__file__).parent / "data" / "golden_steps.json"
ROOT = Path(__file__).resolve().parents[2]
SEEDS = (0, 1, 2, 3)
STEPS = 25
#: (label, source, instance, compile options); the instance-10 models are large (slow)
MODELS: list[tuple[str, str, int, dict[str, bool]]] = [
    ("armadillo", "plp", 0, {}),
    ("armadillo-plain", "plp", 0, {"fast": False}),
    ("sysadmin_pomdp-1", "sysadmin_pomdp", 1, {}),
    ("sysadmin_pomdp-1-plain", "sysadmin_pomdp", 1, {"fast": False, "sparse": False}),
    ("elevators_pomdp-1", "elevators_pomdp", 1, {}),
    ("traffic_pomdp-1", "traffic_pomdp", 1, {}),
    ("crossing_traffic_pomdp-1", "crossing_traffic_pomdp", 1, {}),
    ("elevators_pomdp-10", "elevators_pomdp", 10, {}),
    ("traffic_pomdp-10", "traffic_pomdp", 10, {}),
    ("recon_pomdp-10", "recon_pomdp", 10, {}),
    ("tamarisk_pomdp-10", "tamarisk_pomdp", 10, {}),
]
SLOW = {"elevators_pomdp-10", "traffic_pomdp-10", "recon_pomdp-10", "tamarisk_pomdp-10"}


def load(source: str, instance: int, cache_dir: Any, opts: dict[str, bool]) -> CompiledModel:
    if source == "plp":
        from rospomdp.io.plp import read_plp_folder

        model = read_plp_folder(ROOT / "examples" / "armadillo")
    else:
        from rospomdp.io.rddl import read_rddl
        from rospomdp.io.rddl.corpus import problem

        model = read_rddl(problem(source).folder, instance)
    return compile_model(model, cache_dir=cache_dir, **opts)


def crc(a: np.ndarray) -> int:
    return zlib.crc32(np.ascontiguousarray(a, dtype=np.int64).tobytes())


def walk(cm: CompiledModel, seed: int) -> dict[str, Any]:
    """A seeded walk: mostly legal actions, every fifth step an arbitrary one (the invalid
    path); restarts from ``init`` when done."""
    pick = np.random.default_rng(seed)
    stream = seed_stream(seed, 3)
    s, out = cm.new_state(), cm.new_state()
    cm.init(s, stream)
    rows: list[list[Any]] = []
    init_crc = crc(s)
    for t in range(STEPS):
        legal = np.array([cm.legal(s, a) for a in range(cm.n_actions)], dtype=np.int64)
        ok = np.flatnonzero(legal)
        if t % 5 == 4 or not len(ok):
            a = int(pick.integers(cm.n_actions))
        else:
            a = int(ok[pick.integers(len(ok))])
        obs, r, done = cm.step(s, a, out, stream)
        rows.append([a, int(obs), float(r), bool(done), crc(out), crc(legal)])
        s, out = out, s
        if done:
            cm.init(s, stream)
    return {"init": init_crc, "steps": rows}


def record(cache_dir: Any) -> dict[str, Any]:
    data = {}
    for label, source, k, opts in MODELS:
        cm = load(source, k, cache_dir, opts)
        data[label] = {str(seed): walk(cm, seed) for seed in SEEDS}
        print(label, file=sys.stderr)
    return data


@pytest.mark.parametrize(
    "label", [pytest.param(m[0], marks=[pytest.mark.slow] if m[0] in SLOW else []) for m in MODELS]
)
def test_same_samples_as_recorded(label: str, cache_dir: Any) -> None:
    want = json.loads(DATA.read_text())[label]
    _, source, k, opts = next(m for m in MODELS if m[0] == label)
    cm = load(source, k, cache_dir, opts)
    for seed in SEEDS:
        got = walk(cm, seed)
        exp = want[str(seed)]
        assert got["init"] == exp["init"], (label, seed)
        for t, (g, e) in enumerate(zip(got["steps"], exp["steps"], strict=True)):
            where = f"{label} seed {seed} step {t}"
            assert g[:2] == e[:2], where  # action, observation id
            assert math.isclose(g[2], e[2], rel_tol=1e-12, abs_tol=1e-12), where
            assert g[3:] == e[3:], where  # done, next state, legal actions


if __name__ == "__main__":
    import tempfile

    if sys.argv[1:] != ["--record"]:
        sys.exit(__doc__)
    with tempfile.TemporaryDirectory() as d:
        DATA.write_text(json.dumps(record(d), indent=None, separators=(",", ":")) + "\n")
