#!/usr/bin/env python3
"""A simulated ARMadillo as real ROS services: every skill of the mapping, with outcomes sampled
from a true world of the model by the reference interpreter.

    python examples/armadillo/ros/robot_node.py --model examples/armadillo --world 1 --seed 3

It serves exactly the services ``mapping.yaml`` names (one per destination for navigation),
decodes each request back into the ground action, steps the hidden true state, and answers with
the raw response value the mapping maps to the sampled observation. It prints ``robot ready``
once every service is advertised and ``goal reached`` when the true state reaches the goal.
Needs the planner's Python (numpy, the model); ROS_MASTER_URI etc. come from the environment.
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
import os
import re
import sys
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
log = logging.getLogger("armadillo_robot")
_ONE = re.compile(r"^\{([^{}]+)\}$")
_ANY = re.compile(r"\{([^{}]+)\}")


class SimRobot:
    """The true world behind the services: a state dict stepped by ``interpreter.step``."""

    def __init__(
        self,
        model,
        world: int | None,
        seed: int,
        trace: Path | None,
        delay: float,
        faults: dict[int, str] | None = None,
    ):
        from rospomdp.execution.world import world_model
        from rospomdp.model.interpreter import sample_initial_state

        self.model = model
        self.rng = np.random.default_rng(seed)
        self.state = sample_initial_state(world_model(model, world), self.rng)
        self.ground = {a.name: a for a in model.grounding.actions}
        self.obs_index = {k[0]: i for i, k in enumerate(model.grounding.observ.keys)}
        self.lock = threading.Lock()
        self.trace = trace
        self.delay = delay
        self.done = False
        self.steps = 0
        self.total_reward = 0.0
        self.calls = 0
        self.faults = faults or {}

    def symbol(self, schema: str, obs) -> str:
        from rospomdp.model.pomdp import INVALID

        if obs == INVALID:
            return INVALID
        a = self.model.actions[schema]
        names = a.observes if a.observes is not None else tuple(self.obs_index)
        f = self.model.fluents[names[0]]
        v = obs[self.obs_index[names[0]]]
        if f.range in self.model.types:
            objs = self.model.types[f.range].objects
            return v if isinstance(v, str) else objs[int(v)]
        return "true" if v is True else "false" if v is False else str(v)

    def act(self, schema: str, args: tuple[str, ...]) -> str:
        """Execute one ground action on the true state; the observation symbol."""
        from rospomdp.model.interpreter import step
        from rospomdp.model.pomdp import INVALID

        name = f"{schema}({','.join(args)})" if args else schema
        with self.lock:
            self.calls += 1
            fault = self.faults.get(self.calls)
        if fault is not None:
            return self._fault(fault, name)
        if self.delay:
            time.sleep(self.delay)
        with self.lock:
            ga = self.ground.get(name)
            if ga is None:  # pruned at build time: false on constants, so never legal
                sym, reward, done = INVALID, float(self.model.invalid_penalty), False
            else:
                self.state, obs, reward, done = step(self.model, self.state, ga, self.rng)
                sym = self.symbol(schema, obs)
            self.steps += 1
            self.total_reward += reward
            self.done = self.done or done
            rec = {"step": self.steps, "action": name, "observation": sym, "reward": reward,
                   "done": bool(done), "t": time.time()}  # fmt: skip
            if self.trace is not None:
                with open(self.trace, "a") as f:
                    f.write(json.dumps(rec) + "\n")
        log.info("%s -> %s (reward %g)%s", name, sym, reward, " GOAL" if done else "")
        if done:
            print("goal reached", flush=True)
        return sym

    def _fault(self, kind: str, name: str) -> str:
        """An injected misbehaviour instead of the skill (the true state does not change)."""
        log.warning("injected fault '%s' on call %d (%s)", kind, self.calls, name)
        if kind == "raise":
            raise RuntimeError(f"injected fault on call {self.calls}")
        if kind == "hang":
            time.sleep(3600)
        if kind == "crash":
            os._exit(17)
        return "banana"  # 'garbage': a value the mapping does not know


def serve(robot: SimRobot, mapping, rospy) -> list:
    """Advertise one rospy service per concrete service name of every mapped action."""
    from rospomdp.ros.srvgen import service_class

    services = []
    for spec in mapping.actions.values():
        cls = service_class(spec.srv_type)
        resp_cls = cls._response_class
        inverse = {sym: raw for raw, sym in (spec.values or ())}
        from_field = {}
        for f, tmpl in spec.request:
            m = _ONE.match(tmpl) if isinstance(tmpl, str) else None
            if m:
                from_field[m.group(1)] = f
        in_name = _ANY.findall(spec.service)
        ptypes = dict(spec.params)
        for p, _ in spec.params:
            if p not in from_field and p not in in_name:
                raise SystemExit(
                    f"{mapping.path}: action {spec.name}: parameter '{p}' is "
                    "neither in the service name nor a whole request field"
                )
        choices = [mapping.objects[ptypes[p]] for p in in_name]
        for combo in itertools.product(*choices):
            fixed = dict(zip(in_name, combo, strict=True))

            def handler(req, spec=spec, fixed=fixed, from_field=from_field, inverse=inverse,
                        resp_cls=resp_cls):  # fmt: skip
                args = tuple(
                    fixed[p] if p in fixed else str(getattr(req, from_field[p]))
                    for p, _ in spec.params
                )
                sym = robot.act(spec.name, args)
                return resp_cls(**{spec.response_field: inverse.get(sym, sym)})

            name = spec.service_name(fixed) if in_name else spec.service_name({})
            services.append(rospy.Service(name, cls, handler))
    return services


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", default=str(HERE.parent), help="model folder (PLP)")
    p.add_argument("--mapping", default=str(HERE / "mapping.yaml"))
    p.add_argument("--world", type=int, default=None,
                   help="fix the true world: option N of the initial choice (1: can in the "
                        "corridor, 2: outside lab 211); default: sampled")  # fmt: skip
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--trace", default=None, help="append each step as a JSON line to this file")
    p.add_argument("--delay", type=float, default=0.0, help="seconds each skill takes")
    p.add_argument("--node-name", default="armadillo_sim")
    p.add_argument("--fault", action="append", default=[], metavar="N:KIND",
                   help="misbehave on the N-th service call: raise, hang, crash (exit at once) "
                        "or garbage (answer a value the mapping does not know); repeatable")  # fmt: skip
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(name)s: %(message)s")  # fmt: skip

    import rosgraph
    import rospy

    from rospomdp.io.loader import load_model
    from rospomdp.ros.mapping import load_mapping
    from rospomdp.ros.srvgen import generate_srv_modules

    faults = {}
    for f in args.fault:
        n, _, kind = f.partition(":")
        if not n.isdigit() or kind not in ("raise", "hang", "crash", "garbage"):
            p.error(f"--fault {f!r}: expected N:raise|hang|crash|garbage")
        faults[int(n)] = kind
    model = load_model(args.model)
    mapping = load_mapping(args.mapping)
    import tempfile

    srv_tmp = tempfile.TemporaryDirectory(prefix="rospomdp_srv_")  # removed at exit
    generate_srv_modules(mapping.srv_files, srv_tmp.name)
    trace = Path(args.trace) if args.trace else None
    robot = SimRobot(model, args.world, args.seed, trace, args.delay, faults)
    deadline = time.monotonic() + 15
    while not rosgraph.is_master_online():
        if time.monotonic() > deadline:
            print(f"no ROS master at {rosgraph.get_master_uri()}", file=sys.stderr)
            return 3
        time.sleep(0.05)
    rospy.init_node(args.node_name, disable_signals=True)
    services = serve(robot, mapping, rospy)
    print(f"robot ready: {len(services)} services, world {args.world or 'sampled'}", flush=True)
    stop = threading.Event()
    import signal

    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    while not stop.wait(0.2):
        pass
    rospy.signal_shutdown("robot stopped")
    srv_tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
