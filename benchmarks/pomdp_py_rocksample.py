"""pomdp_py's own RockSample example and POMCP, run for ``benchmarks/quality.py``.

Runs in the separate venv made by ``benchmarks/pomdp_py_env.sh``, as a subprocess of
quality.py, and imports nothing of rospomdp.

It uses pomdp_py's ``RockSampleProblem`` classes unchanged: its transition, observation and
reward models, its random-legal rollout policy, and its particle belief with POMCP's own
belief update. The layout, the true rock qualities, the discount, the per-move time and the
step cap come from the command line, so both planners face the same episodes. Each episode's
result is one stdout line ``RESULT {json}`` (pomdp_py prints its own lines too).

pomdp_py's example differs from the standard RockSample (benchmarks/domains/README.md) in two
ways, both in its favour:
- a move off the grid, other than east, is clamped at no cost instead of costing -100;
- sampling an empty cell pays 0 instead of -100.
Both are actions that a good policy never takes, so returns are still comparable. Its "north"
is y - 1. Rocks sit at the same (x, y) cells, so the geometry is the same.

    .venv-pomdp-py/bin/python pomdp_py_rocksample.py --layout '{"n": 7, ...}' \
        --seeds 0,1 --good '[[true, ...], [false, ...]]' --time 1.0
It also refills a belief that pomdp_py's own update leaves empty ("Particle deprivation")
by rejection sampling, counted per episode as ``deprived``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import random
import sys
import time
from typing import Any

#: prefix of the result lines on stdout (pomdp_py prints progress lines of its own)
RESULT = "RESULT "


def run_episode(job: dict[str, Any]) -> dict[str, Any]:
    """One episode of pomdp_py's POMCP on pomdp_py's RockSample; returns its figures."""
    import pomdp_py
    from pomdp_py.problems.rocksample import rocksample_problem as rs

    seed = int(job["seed"])
    random.seed(seed)
    n = int(job["n"])
    rocks = [tuple(r) for r in job["rocks"]]
    rock_locs = {pos: i for i, pos in enumerate(rocks)}
    good = job["good"]
    rocktypes = tuple(rs.RockType.GOOD if g else rs.RockType.BAD for g in good)
    init_state = rs.State(tuple(job["start"]), rocktypes, False)
    particles = []
    for _ in range(int(job["particles"])):
        types = tuple(rs.RockType.random() for _ in range(len(rocks)))
        particles.append(rs.State(tuple(job["start"]), types, False))
    init_belief = pomdp_py.Particles(particles)
    problem = rs.RockSampleProblem(n, len(rocks), init_state, rock_locs, init_belief)
    planner = pomdp_py.POMCP(
        max_depth=int(job["max_depth"]),
        discount_factor=float(job["discount"]),
        planning_time=float(job["time"]),
        exploration_const=float(job["exploration_const"]),
        rollout_policy=problem.agent.policy_model,
        num_visits_init=int(job["num_visits_init"]),
        show_progress=False,
    )
    gamma, disc, undisc = 1.0, 0.0, 0.0
    sims: list[int] = []
    plan_s: list[float] = []
    steps = 0
    deprived = 0
    lost = False
    t0 = time.perf_counter()
    for _ in range(int(job["horizon"])):
        action = planner.plan(problem.agent)
        sims.append(int(planner.last_num_sims))
        plan_s.append(float(planner.last_planning_time))
        reward = problem.env.state_transition(action, execute=True)
        obs = problem.env.provide_observation(problem.agent.observation_model, action)
        problem.agent.update_history(action, obs)
        before = list(problem.agent.belief.particles)
        try:
            planner.update(problem.agent, action, obs)
        except ValueError as e:  # pomdp_py: "Particle deprivation." (no particle in the child)
            if "deprivation" not in str(e):
                raise
            deprived += 1
            if not _rejection_refill(problem, before, action, obs, int(job["particles"])):
                lost = True
                break
        disc += gamma * reward
        undisc += reward
        gamma *= float(job["discount"])
        steps += 1
        if problem.env.state.terminal:
            break
    return {
        "seed": seed,
        "discounted": disc,
        "undiscounted": undisc,
        "steps": steps,
        "sims": sims,
        "plan_seconds": plan_s,
        "wall": time.perf_counter() - t0,
        "exited": bool(problem.env.state.terminal),
        "deprived": deprived,
        "lost": lost,
    }


def _rejection_refill(problem: Any, before: list, action: Any, obs: Any, n: int) -> bool:
    """When pomdp_py's POMCP finds no particle under the real (action, observation), refill
    the belief by rejection sampling from the belief before the step (our planner's belief
    does the same) and drop the tree. False if nothing explains the observation."""
    import pomdp_py

    agent = problem.agent
    new = []
    for _ in range(200 * n):
        s = random.choice(before)
        s2 = agent.transition_model.sample(s, action)
        if agent.observation_model.sample(s2, action) == obs:
            new.append(s2)
            if len(new) >= n:
                break
    if not new:
        return False
    agent.set_belief(pomdp_py.Particles(new))
    agent.tree = None
    return True


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--layout", required=True, help='JSON {"n": 7, "start": [0, 3], "rocks": [[2, 0], ...]}'
    )
    ap.add_argument("--seeds", required=True, help="comma-separated episode seeds")
    ap.add_argument(
        "--good",
        required=True,
        help="JSON list, per seed, of the true rock qualities (list of bools)",
    )
    ap.add_argument("--time", type=float, default=1.0, help="planning seconds per move")
    ap.add_argument("--horizon", type=int, default=100, help="step cap per episode")
    ap.add_argument("--discount", type=float, default=0.95)
    ap.add_argument("--max-depth", type=int, default=100, help="POMCP search depth")
    ap.add_argument("--particles", type=int, default=1000, help="initial belief particles")
    ap.add_argument(
        "--exploration-const",
        type=float,
        default=5.0,
        help="UCB constant (pomdp_py's RockSample example uses 5)",
    )
    ap.add_argument(
        "--num-visits-init",
        type=int,
        default=1,
        help="initial visit count of new nodes (the example uses 1)",
    )
    ap.add_argument("--workers", type=int, default=1, help="episodes run at once")
    args = ap.parse_args(argv)
    layout = json.loads(args.layout)
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    goods = json.loads(args.good)
    if len(goods) != len(seeds):
        ap.error(f"--good has {len(goods)} entries for {len(seeds)} seeds")
    jobs = [
        {
            **layout,
            "seed": s,
            "good": g,
            "time": args.time,
            "horizon": args.horizon,
            "discount": args.discount,
            "max_depth": args.max_depth,
            "particles": args.particles,
            "exploration_const": args.exploration_const,
            "num_visits_init": args.num_visits_init,
        }
        for s, g in zip(seeds, goods, strict=True)
    ]
    if args.workers > 1:
        with mp.get_context("spawn").Pool(args.workers) as pool:
            for res in pool.imap_unordered(run_episode, jobs):
                print(RESULT + json.dumps(res), flush=True)
    else:
        for job in jobs:
            print(RESULT + json.dumps(run_episode(job)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
