#!/usr/bin/env python3
"""A simulated ARMadillo as real ROS services and actions: every skill of the mapping, with
outcomes sampled from a true world of the model by the reference interpreter.

    python examples/armadillo/ros/robot_node.py --model examples/armadillo --world 1 --seed 3
    python examples/armadillo/ros/robot_node.py --mapping examples/armadillo/ros/mapping_action.yaml \
        --time-scale 0.05      # navigation as an actionlib server, 20 s runs take 1 s

It serves exactly the services ``mapping.yaml`` names (one per destination for navigation),
and an actionlib server for each ``action_server`` entry: such a skill takes the simulated time
its PLP's runtime distribution gives (``runtime_given_success``/``failure``, times
``--time-scale``), publishing its progress (0..1) as feedback every 50 ms (and on the
mapping's ``monitor.progress`` topic, if it names one); a goal cancelled before it ends is
preempted and leaves the true state as it was. A ``topic`` entry (a Detect skill) is a
detector: each new subscriber to one of its topics (the dispatcher subscribes once per Detect
call) gets one reading, the Detect action sampled on the true state, as ``std_msgs/Bool``
(true: detected; an invalid Detect reads false).

Misbehaviour on purpose (environment variables, for the monitoring tests):
``ROSPOMDP_SIM_OVERRUN=SCHEMA:N:F[,...]`` makes the N-th goal of SCHEMA take F times its
runtime; ``ROSPOMDP_SIM_STALL=SCHEMA:N[,...]`` freezes the N-th goal's progress at 0.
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
        time_scale: float = 1.0,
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
        self.time_scale = time_scale
        self.preempted = 0
        from rospomdp.ros.scaffold import plp_runtimes

        self.runtimes = {a: plp_runtimes(model, a) for a in model.actions}
        self.goals: dict[str, int] = {}  # goals started per schema
        self.overrun = _env_faults("ROSPOMDP_SIM_OVERRUN", 3)
        self.stall = _env_faults("ROSPOMDP_SIM_STALL", 2)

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
        name = f"{schema}({','.join(args)})" if args else schema
        with self.lock:
            self.calls += 1
            fault = self.faults.get(self.calls)
        if fault is not None:
            return self._fault(fault, name)
        if self.delay:
            time.sleep(self.delay)
        with self.lock:
            state, sym, reward, done = self._step(schema, name)
            return self._commit(name, state, sym, reward, done)

    def _step(self, schema: str, name: str):
        """(next state, symbol, reward, done) of one ground action, not yet applied."""
        from rospomdp.model.interpreter import step
        from rospomdp.model.pomdp import INVALID

        ga = self.ground.get(name)
        if ga is None:  # pruned at build time: false on constants, so never legal
            return self.state, INVALID, float(self.model.invalid_penalty), False
        state, obs, reward, done = step(self.model, self.state, ga, self.rng)
        return state, self.symbol(schema, obs), reward, done

    def runtime(self, schema: str, sym: str) -> float:
        """Seconds the skill takes: a draw from its PLP runtime distribution for the outcome
        (success, else failure), times ``time_scale``; 0 for an invalid action or none given."""
        given = "success" if sym in ("success", "observed_true", "observed_false") else "failure"
        dists = [d for d in self.runtimes.get(schema, ()) if d[0] == given]
        if sym == "invalid" or not dists:
            return 0.0
        _, kind, a, b = dists[0]
        if kind == "uniform":
            t = self.rng.uniform(a, b)
        elif kind == "normal":
            t = self.rng.normal(a, np.sqrt(b))
        elif kind == "gamma":
            t = self.rng.gamma(a, b)
        else:  # exp(rate)
            t = self.rng.exponential(1.0 / a)
        return max(0.0, float(t)) * self.time_scale

    def act_goal(self, schema: str, args: tuple[str, ...], server, progress) -> str | None:
        """Run one goal of an action server: its runtime with feedback, then the outcome; None
        if it was preempted (the true state then stays as it was)."""
        name = f"{schema}({','.join(args)})" if args else schema
        with self.lock:  # the robot does one skill at a time
            self.calls += 1
            fault = self.faults.get(self.calls)
            if fault is not None:
                return self._fault(fault, name)
            state, sym, reward, done = self._step(schema, name)
            duration = self.runtime(schema, sym)
            n = self.goals[schema] = self.goals.get(schema, 0) + 1
            if (schema, n) in self.overrun:
                duration *= float(self.overrun[schema, n])
                print(f"{name}: told to overrun: {duration:.2f} s", file=sys.stderr, flush=True)
            stalled = (schema, n) in self.stall
            t0 = time.monotonic()
            while (left := duration - (time.monotonic() - t0)) > 0:
                if server.is_preempt_requested():
                    self.preempted += 1
                    print(f"{name} preempted after {duration - left:.2f} s of {duration:.2f} s",
                          file=sys.stderr, flush=True)  # fmt: skip
                    return None
                progress(0.0 if stalled else 1.0 - left / duration)
                time.sleep(min(0.05, left))
            progress(0.0 if stalled else 1.0)
            time.sleep(0.05)  # feedback and result travel apart: let the last feedback go first
            return self._commit(name, state, sym, reward, done)

    def _commit(self, name: str, state, sym: str, reward: float, done: bool) -> str:
        """Apply a step to the true state and trace it (the caller holds ``lock``)."""
        self.state = state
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


def _env_faults(var: str, parts: int) -> dict[tuple[str, int], str]:
    """``SCHEMA:N[:X],...`` from the environment -> {(schema, n): x}."""
    out = {}
    for item in filter(None, os.environ.get(var, "").split(",")):
        f = item.split(":")
        if len(f) != parts or not f[1].isdigit():
            raise SystemExit(
                f"{var}={item!r}: expected SCHEMA:N" + (":FACTOR" if parts == 3 else "")
            )
        out[f[0], int(f[1])] = f[2] if parts == 3 else ""
    return out


def serve(robot: SimRobot, mapping, rospy) -> list:
    """Advertise one rospy service (or actionlib server) per concrete name of every mapped
    action."""
    from rospomdp.ros.srvgen import action_parts, service_class

    services = []
    for spec in mapping.actions.values():
        if spec.kind == "topic":
            services.extend(detector(robot, spec, mapping, rospy))
            continue
        if spec.kind == "action":
            cls, _, resp_cls, fb_cls = action_parts(spec.srv_type)
        else:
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

            def args_of(req, spec=spec, fixed=fixed, from_field=from_field):
                return tuple(
                    fixed[p] if p in fixed else str(getattr(req, from_field[p]))
                    for p, _ in spec.params
                )

            def handler(req, spec=spec, args_of=args_of, inverse=inverse, resp_cls=resp_cls):
                sym = robot.act(spec.name, args_of(req))
                return resp_cls(**{spec.response_field: inverse.get(sym, sym)})

            handler.args_of = args_of  # type: ignore[attr-defined]

            name = spec.service_name(fixed) if in_name else spec.service_name({})
            if spec.kind == "action":
                services.append(action_server(robot, spec, name, cls, resp_cls, fb_cls, handler))
            else:
                services.append(rospy.Service(name, cls, handler))
    return services


def detector(robot: SimRobot, spec, mapping, rospy) -> list:
    """One ``std_msgs/Bool`` publisher per concrete topic of a ``topic`` entry (every parameter
    in the topic name); each new subscriber gets one fresh reading of the Detect action, so
    every Detect call is one sample of its PLP (true/false positive probabilities)."""
    from std_msgs.msg import Bool

    ptypes = dict(spec.params)
    names = [p for p, _ in spec.params]
    missing = [p for p in names if p not in _ANY.findall(spec.service)]
    if missing:
        raise SystemExit(f"{mapping.path}: action {spec.name}: parameter '{missing[0]}' is not "
                         "in the topic name")  # fmt: skip
    pubs = []
    for combo in itertools.product(*(mapping.objects[ptypes[p]] for p in names)):
        args = tuple(combo)

        class Reading(rospy.SubscribeListener):
            def peer_subscribe(self, topic, topic_publish, peer_publish, args=args):
                sym = robot.act(spec.name, args)
                peer_publish(Bool(data=sym == spec.constant))

        name = spec.service_name(dict(zip(names, combo, strict=True)))
        pubs.append(rospy.Publisher(name, Bool, queue_size=1, subscriber_listener=Reading()))
    return pubs


def action_server(robot: SimRobot, spec, name: str, cls, resp_cls, fb_cls, handler):
    """A SimpleActionServer running each goal for its PLP runtime (``SimRobot.act_goal``)."""
    import actionlib

    fb_field = spec.feedback_field or next(iter(fb_cls.__slots__), None)
    inverse = {sym: raw for raw, sym in (spec.values or ())}

    topic = None
    if spec.progress is not None:  # the PLP's progress measure, on its own topic
        import rospy
        from std_msgs.msg import Float32

        topic = rospy.Publisher(spec.progress.topic, Float32, queue_size=10)

    def execute(goal):
        args = handler.args_of(goal)

        def progress(x: float) -> None:
            if fb_field:
                server.publish_feedback(fb_cls(**{fb_field: x}))
            if topic is not None:
                topic.publish(Float32(data=x))

        sym = robot.act_goal(spec.name, args, server, progress)
        if sym is None:
            server.set_preempted()
        else:
            server.set_succeeded(resp_cls(**{spec.response_field: inverse.get(sym, sym)}))

    server = actionlib.SimpleActionServer(name, cls, execute, auto_start=False)
    server.start()
    return server


def _wait_master(rosgraph, timeout: float = 15.0) -> bool:
    deadline = time.monotonic() + timeout
    while not rosgraph.is_master_online():
        if time.monotonic() > deadline:
            print(f"no ROS master at {rosgraph.get_master_uri()}", file=sys.stderr)
            return False
        time.sleep(0.05)
    return True


def _read_params(parser, args, flags, rospy) -> None:
    """Fold the node's private parameters into ``args`` (a flag given wins); a bad one ends
    the node with the parameter's name."""
    from rospomdp.ros.params import ParamError, apply_params, given_on_command_line, private_params

    try:
        unknown = apply_params(parser, args, private_params(rospy),
                               given_on_command_line(parser, flags))  # fmt: skip
    except ParamError as e:
        rospy.signal_shutdown("bad parameter")
        parser.error(str(e))
    for name in unknown:
        log.warning("ignoring the private parameter ~%s: the robot has no such setting", name)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", default=str(HERE.parent), help="model folder (PLP)")
    p.add_argument("--mapping", default=str(HERE / "mapping.yaml"))
    p.add_argument("--world", type=int, default=None,
                   help="fix the true world: option N of the initial choice (1: can in the "
                        "corridor, 2: outside lab 211); default: sampled")  # fmt: skip
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--world-model", default=None, metavar="TRUE_MODEL",
                   help="step this model instead (same structure as --model, other "
                        "probabilities): a world that differs from the planner's model")  # fmt: skip
    p.add_argument("--trace", default=None, help="append each step as a JSON line to this file")
    p.add_argument("--delay", type=float, default=0.0, help="seconds each service skill takes")
    p.add_argument("--time-scale", type=float, default=1.0,
                   help="action skills take their PLP runtime times this (default 1)")  # fmt: skip
    p.add_argument("--node-name", default="armadillo_sim")
    p.add_argument("--fault", action="append", default=[], metavar="N:KIND",
                   help="misbehave on the N-th service call: raise, hang, crash (exit at once) "
                        "or garbage (answer a value the mapping does not know); repeatable")  # fmt: skip
    p.add_argument("--rosparam", action="store_true",
                   help="also read every setting from the node's private parameters (~world, "
                        "~seed, ~mapping ...; a flag given here wins), as launch/armadillo.launch "
                        "starts it")  # fmt: skip
    from rospomdp.ros.params import split_ros_args

    flags, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    args = p.parse_args(flags)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(name)s: %(message)s")  # fmt: skip

    import rosgraph
    import rospy

    if args.rosparam:  # the node first: its private parameters are settings like the flags
        if not _wait_master(rosgraph):
            return 3
        rospy.init_node(args.node_name, argv=[sys.argv[0], *ros_args], disable_signals=True)
        _read_params(p, args, flags, rospy)
    if args.world == 0:  # a launch file's "sampled"
        args.world = None

    from rospomdp.io.loader import load_model
    from rospomdp.ros.mapping import load_mapping
    from rospomdp.ros.srvgen import generate_action_modules, generate_srv_modules

    faults = {}
    for f in args.fault:
        n, _, kind = f.partition(":")
        if not n.isdigit() or kind not in ("raise", "hang", "crash", "garbage"):
            p.error(f"--fault {f!r}: expected N:raise|hang|crash|garbage")
        faults[int(n)] = kind
    model = load_model(args.model)
    if args.world_model:
        from rospomdp.execution.world import check_compatible

        true = load_model(args.world_model)
        check_compatible(model, true, args.world_model)
        model = true
    mapping = load_mapping(args.mapping)
    import tempfile

    srv_tmp = tempfile.TemporaryDirectory(prefix="rospomdp_srv_")  # removed at exit
    generate_srv_modules(mapping.srv_files, srv_tmp.name)
    generate_action_modules(mapping.action_files, srv_tmp.name)
    trace = Path(args.trace) if args.trace else None
    if not args.time_scale >= 0:
        p.error("--time-scale must be >= 0")
    robot = SimRobot(model, args.world, args.seed, trace, args.delay, faults, args.time_scale)
    if not args.rosparam:
        if not _wait_master(rosgraph):
            return 3
        rospy.init_node(args.node_name, argv=[sys.argv[0], *ros_args], disable_signals=True)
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
