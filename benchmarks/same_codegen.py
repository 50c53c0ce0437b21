"""Whether two rospomdp source trees turn every model of the repository into the same outputs.

For each model (``examples/``, ``benchmarks/domains/``, the RDDL test model of
``tests/io/rddl/helpers.py``, the reference ROS-POMDP/PLP examples when present, and the first
and last instance of each IPPC POMDP domain of ``rddlrepository``) it records, in a fresh process
per source tree: the generated simulator source for each compile option set (default,
``fast=False``, ``fast=False, sparse=False``), the RDDL writer's domain and instance text, and
a seeded walk of the reference interpreter (state, observation, reward, done for every step).
A model that a tree refuses records the error text instead. Each generated simulator also
takes a seeded walk of its own (``init``, then legal actions drawn uniformly through ``step``),
run as plain Python (``NUMBA_DISABLE_JIT=1`` in the recording process): two texts that differ
must still compute the same states, observations, rewards and draws. Then it compares the two records
and prints one line per output, ``same`` or ``DIFFERENT`` with the first differing lines; it
exits 1 if anything differs. The generator's source hash (which changes with any edit of the
generator) is masked in the generated source.

    git archive main src | tar -x -C /tmp/base && \\
        nice -n 15 .venv/bin/python benchmarks/same_codegen.py --baseline-src /tmp/base/src
"""

from __future__ import annotations

import argparse
import difflib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
#: compile option sets whose generated source is compared
OPTIONS: tuple[dict[str, bool], ...] = ({}, {"fast": False}, {"fast": False, "sparse": False})
WALK_STEPS = 30


def model_paths(tmp: Path) -> list[tuple[str, Path, Any]]:
    """(label, path, instance) of every model compared."""
    sys.path.insert(0, str(ROOT))
    from tests.io.rddl.helpers import DOMAIN, INSTANCE
    from tests.reference import REF

    out: list[tuple[str, Path, Any]] = []
    for folder in sorted((ROOT / "examples").iterdir()) + sorted(
        (ROOT / "benchmarks/domains").iterdir()
    ):
        if folder.is_dir():
            out.append((folder.relative_to(ROOT).as_posix(), folder, None))
    tiny = tmp / "tiny"
    tiny.mkdir()
    (tiny / "domain.rddl").write_text(DOMAIN)
    (tiny / "instance.rddl").write_text(INSTANCE)
    out.append(("tests/io/rddl/helpers.py", tiny, None))
    if REF.is_dir():
        found = {
            p.parent
            for pattern in ("**/environment*.xml", "**/*.rddl")
            for p in REF.glob(pattern)
            if "ROS-POMDP-Examples" in p.parts or "PLP-repo" in p.parts
        }
        out.extend(("ref/" + p.relative_to(REF).as_posix(), p, None) for p in sorted(found))
    from rospomdp.io.rddl.corpus import ippc_pomdp

    for prob in ippc_pomdp():
        for k in sorted({1, len(prob.instances)}):
            out.append((f"ippc/{prob.name}-{k}", prob.folder, k))
    return out


def walk(model: Any) -> list[str]:
    """A seeded walk of the reference interpreter (legal actions drawn uniformly)."""
    import numpy as np

    from rospomdp.model import interpreter as interp

    rng = np.random.default_rng(0)
    acts = model.grounding.actions
    s = interp.sample_initial_state(model, rng)
    lines = []
    for _ in range(WALK_STEPS):
        legal = [a for a in acts if interp.is_legal(model, s, a)]
        if not legal:
            lines.append("no legal action")
            break
        a = legal[int(rng.integers(len(legal)))]
        s, obs, r, done = interp.step(model, s, a, rng)
        lines.append(repr((a, sorted(s.items()), obs, r, done)))
        if done:
            s = interp.sample_initial_state(model, rng)
    return lines


def sim_walk(src: str, tmp: Path) -> list[str]:
    """A seeded walk of a generated simulator ``src``: init, then uniformly drawn legal
    actions through ``step`` (restarting at ``done``)."""
    import hashlib

    import numpy as np

    from rospomdp.compile.cache import import_module
    from rospomdp.compile.rng import seed_stream

    path = tmp / f"walk_{hashlib.sha256(src.encode()).hexdigest()[:16]}.py"
    path.write_text(src)
    mod = import_module(path)
    if hasattr(mod, "popcount"):  # numba's intrinsic has no pure-Python form
        mod.popcount = lambda x: bin(int(x) & 0xFFFFFFFFFFFFFFFF).count("1")
    pick = np.random.default_rng(0)
    stream = seed_stream(0)
    s, out = np.zeros(mod.N_STATE, dtype=np.int64), np.zeros(mod.N_STATE, dtype=np.int64)
    np.seterr(over="ignore")  # the stream's uint64 arithmetic wraps, as compiled
    mod.init(s, stream)
    lines = [repr(s.tolist())]
    for _ in range(WALK_STEPS):
        legal = [a for a in range(mod.N_ACTIONS) if mod.legal(s, a)]
        if not legal:
            lines.append("no legal action")
            break
        a = legal[int(pick.integers(len(legal)))]
        obs, r, done = mod.step(s, a, out, stream)
        s, out = out, s
        lines.append(repr((a, s.tolist(), int(obs), float(r), bool(done), int(stream[0]))))
        if done:
            mod.init(s, stream)
    return lines


def dump(out: Path) -> None:
    """Record every output of every model with the rospomdp on ``sys.path``."""
    from rospomdp.compile.codegen.module import generate
    from rospomdp.compile.codegen.version import generator_hash
    from rospomdp.io.loader import load_model
    from rospomdp.io.rddl.writer import render

    rec: dict[str, str] = {}

    def put(key: str, fn: Any, *args: Any) -> None:
        try:
            rec[key] = fn(*args)
        except Exception as exc:  # the refusal is part of the behaviour compared
            rec[key] = f"error: {type(exc).__name__}: {exc}"

    def simulator(model: Any, opts: dict[str, bool]) -> str:
        return generate(model, **opts).replace(generator_hash(), "<generator>")

    with tempfile.TemporaryDirectory() as tmp:
        for label, path, inst in model_paths(Path(tmp)):
            opts = {"instance": inst} if inst is not None else {}
            try:
                model = load_model(path, **opts)
            except Exception as exc:
                rec[f"{label} load"] = f"error: {type(exc).__name__}: {exc}"
                continue
            for o in OPTIONS:
                name = ",".join(f"{k}={v}" for k, v in o.items()) or "default"
                put(f"{label} simulator {name}", simulator, model, o)
                text = rec[f"{label} simulator {name}"]
                if not text.startswith("error: "):
                    put(
                        f"{label} simulator {name} walk",
                        lambda t: "\n".join(sim_walk(t, Path(tmp))),
                        text,
                    )
            put(f"{label} rddl", lambda m: "\n".join(render(m)), model)
            put(f"{label} interpreter", lambda m: "\n".join(walk(m)), model)
            print(label, file=sys.stderr, flush=True)
    out.write_text(json.dumps(rec, indent=0))


def record(src: Path, out: Path) -> dict[str, str]:
    # the simulators' walks run as plain Python: the generated text's meaning, not numba's
    env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_DISABLE_JIT": "1"}
    cmd = [sys.executable, __file__, "--dump", str(out), "--src", str(src)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"recording with {src} failed:\n{done.stderr}")
    return json.loads(out.read_text())  # type: ignore[no-any-return]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline-src", type=Path, help="the other tree's src folder")
    ap.add_argument("--src", type=Path, default=ROOT / "src", help="this tree's src folder")
    ap.add_argument("--dump", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.dump:
        sys.path.insert(0, str(args.src.resolve()))
        dump(args.dump)
        return 0
    if args.baseline_src is None:
        ap.error("--baseline-src is required")
    with tempfile.TemporaryDirectory() as tmp:
        base = record(args.baseline_src.resolve(), Path(tmp) / "base.json")
        ours = record(args.src.resolve(), Path(tmp) / "ours.json")
    differ = 0
    for key in sorted(base.keys() | ours.keys()):
        a, b = base.get(key, "<missing>"), ours.get(key, "<missing>")
        if a == b:
            print(f"same       {key} ({len(a.splitlines())} lines)")
            continue
        differ += 1
        print(f"DIFFERENT  {key}")
        diff = difflib.unified_diff(a.splitlines(), b.splitlines(), "base", "this", lineterm="")
        for line in list(diff)[:20]:
            print("    " + line)
    print(f"{len(base.keys() | ours.keys()) - differ} same, {differ} different")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
