"""``rospomdp-dispatcher`` / ``python3 -m rospomdp.ros``: the ROS dispatcher node.

Runs under the robot's system Python with rospy and nothing else (standard library + rospy).
With ``--rosparam`` (what ``rosrun rospomdp dispatcher`` and ``dispatcher.launch`` of the ROS
package in ``ros/rospomdp`` pass) it also takes every setting from its private parameters:
flag ``--foo-bar`` is ``~foo_bar``, and a flag on the command line wins (``params.py``).
Exit codes: 0 stopped by a signal, 2 bad arguments or mapping, 3 no ROS master, 4 cannot listen,
5 the ROS node was shut down under it (e.g. another node took its name).
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from rospomdp.protocol.wire import DEFAULT_PORT

if TYPE_CHECKING:
    from rospomdp.ros.caller import CallResult
    from rospomdp.ros.keeper import KeeperClient
    from rospomdp.ros.mapping import ActionSpec, Mapping

log = logging.getLogger("rospomdp.ros")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rospomdp-dispatcher",
        description="Serve a skill mapping: execute planner actions as ROS service calls.",
    )
    p.add_argument(
        "--mapping", default=None, help="skill-mapping file (.yaml/.yml/.json); required"
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument(
        "--port",
        type=int,
        default=DEFAULT_PORT,
        help=f"TCP port (default {DEFAULT_PORT}; 0 = any free port, printed at start)",
    )
    p.add_argument(
        "--token",
        default=None,
        help="shared token the planner must present (default: $ROSPOMDP_TOKEN); "
        "required for a non-loopback --host",
    )
    p.add_argument(
        "--journal",
        default=None,
        help="append-only file of request ids and results (fsynced before each service call "
        "and before each answer); a restarted dispatcher on the same journal replays results "
        "and never re-runs an action cut off mid-way (default: "
        "$ROS_HOME/rospomdp/journal-PORT.jsonl, ROS_HOME defaulting to ~/.ros)",
    )
    p.add_argument(
        "--rate",
        type=float,
        default=None,
        metavar="N",
        help="at most N execute requests per second per connection (default 10, bursts of 20); "
        "the planner waits and resends what the limit refused",
    )
    p.add_argument(
        "--legacy-port",
        type=int,
        default=None,
        help="also serve the original ROS-POMDP protocol on this loopback port (the original "
        "Solver used 1770); off by default",
    )
    p.add_argument(
        "--timeout",
        action="append",
        default=[],
        dest="timeouts",
        metavar="ACTION=SECONDS",
        help="deadline of one action schema, overriding the mapping's 'timeout'; repeatable "
        "(parameter ~timeouts: a dict, e.g. {robot_navigation: 40})",
    )
    p.add_argument("--node-name", default="rospomdp_dispatcher", help="ROS node name")
    p.add_argument(
        "--rosparam",
        action="store_true",
        help="also read every setting from the node's private parameters (~mapping, ~port, "
        "~token, ~timeouts ...; a flag given here wins), as a roslaunch'ed node does",
    )
    p.add_argument(
        "--master-wait",
        type=float,
        default=10.0,
        help="seconds to wait for the ROS master before giving up (default 10)",
    )
    p.add_argument(
        "--srv-dir",
        default=None,
        help="where to generate custom .srv modules (default: a temporary folder, removed at exit)",
    )
    p.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    return p


def default_journal(port: int) -> str:
    """Where the journal goes without --journal: beside ROS's own logs, one per port."""
    home = os.environ.get("ROS_HOME") or os.path.join(os.path.expanduser("~"), ".ros")
    return os.path.join(home, "rospomdp", f"journal-{port}.jsonl")


def main(argv: Sequence[str] | None = None) -> int:
    from rospomdp.ros.params import split_ros_args

    flags, ros_args = split_ros_args(list(sys.argv[1:] if argv is None else argv))
    parser = _parser()
    args = parser.parse_args(flags)
    logging.basicConfig(
        level=args.log_level,
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    started = False
    if args.rosparam:  # the node first: its parameters are settings like the flags
        code = _start_node(args, ros_args)
        if code is not None:
            return code
        started = True
        code = _read_params(parser, args, flags)
        if code is not None:
            return _refuse(None, code, started)
    try:
        mapping, token, crash_at = _prepare(args)
    except _Refused as e:
        return _refuse(str(e), 2, started)
    if not started:
        code = _start_node(args, ros_args)
        if code is not None:
            return code
    import rosgraph

    return _serve(args, mapping, token, crash_at, rosgraph.get_master_uri())


def _refuse(message: str | None, code: int, started: bool) -> int:
    """Say why the dispatcher cannot start and end its ROS node if it has one."""
    if message:
        print(f"rospomdp-dispatcher: {message}", file=sys.stderr)
    if started:
        import rospy

        rospy.signal_shutdown("cannot start")
    return code


def _read_params(
    parser: argparse.ArgumentParser, args: argparse.Namespace, flags: list[str]
) -> int | None:
    """Fold the node's private parameters into ``args`` (flags given win); 2 on a bad one."""
    import rospy

    from rospomdp.ros.params import ParamError, apply_params, given_on_command_line, private_params

    try:
        unknown = apply_params(
            parser, args, private_params(rospy), given_on_command_line(parser, flags)
        )
    except ParamError as e:
        print(f"rospomdp-dispatcher: {e}", file=sys.stderr)
        return 2
    for name in unknown:
        log.warning("ignoring the private parameter ~%s: the dispatcher has no such setting", name)
    logging.getLogger().setLevel(args.log_level)
    return None


class _Refused(Exception):
    """Bad settings (exit code 2); the message says which and what to do."""


def _prepare(args: argparse.Namespace) -> tuple[Mapping, str | None, str | None]:
    """(mapping, token, crash point) from the settings; ``_Refused`` says why not."""
    if args.mapping is None:
        raise _Refused("--mapping FILE (or the private parameter ~mapping) is required")
    if args.port == 0 and args.journal is None:
        raise _Refused(
            "--port 0 needs --journal FILE (the default journal is named "
            "after the port, so a restart could not find it)"
        )
    from rospomdp.ros.mapping import MappingError, load_mapping
    from rospomdp.ros.server import is_loopback

    token = args.token or os.environ.get("ROSPOMDP_TOKEN") or None
    if token and args.legacy_port is not None:
        raise _Refused(
            "--legacy-port cannot be used with a token: the original "
            "protocol has no field for it, so any process on this machine could drive the robot "
            "without the token. Drop --token/ROSPOMDP_TOKEN (loopback only) to serve the "
            "original planner, or use protocol v1 (tcp://) with the token"
        )
    crash_at = os.environ.get("ROSPOMDP_CRASH_AT") or None
    if not is_loopback(args.host) and not token:
        raise _Refused(
            f"refusing to listen on {args.host} without --token "
            "(a non-loopback address needs a shared token)"
        )
    try:
        mapping = load_mapping(args.mapping)
        mapping = _with_timeouts(mapping, args.timeouts)
    except MappingError as e:
        raise _Refused(str(e)) from None
    return mapping, token, crash_at


def _with_timeouts(mapping: Mapping, items: list[str]) -> Mapping:
    """The mapping with the deadlines of ``--timeout ACTION=SECONDS`` (or ``~timeouts``)."""
    import dataclasses
    import math

    from rospomdp.errors import SourceRef, did_you_mean
    from rospomdp.ros.mapping import MappingError

    actions = dict(mapping.actions)
    for item in items:
        name, _, text = item.partition("=")
        name = name.strip()
        try:
            seconds = float(text)
        except ValueError:
            seconds = math.nan
        if name not in actions:
            hint = did_you_mean(name, actions)
            raise MappingError(
                f"--timeout {item}: no action '{name}' in the mapping"
                + (f" ({hint})" if hint else ""),
                SourceRef(mapping.path),
            )
        if not (math.isfinite(seconds) and seconds > 0):
            raise MappingError(
                f"--timeout {item}: expected ACTION=SECONDS with SECONDS > 0",
                SourceRef(mapping.path),
            )
        actions[name] = dataclasses.replace(actions[name], timeout=seconds)
        log.info("deadline of %s: %g s", name, seconds)
    return dataclasses.replace(mapping, actions=actions)


def _start_node(args: argparse.Namespace, ros_args: list[str]) -> int | None:
    """Wait for the ROS master and register the node; an exit code if that cannot be done."""
    try:
        import rosgraph
        import rospy
    except ImportError as e:
        print(
            f"rospomdp-dispatcher: rospy is not importable ({e}); install Debian's "
            "python3-rospy or run under the robot's ROS Python",
            file=sys.stderr,
        )
        return 2
    uri = rosgraph.get_master_uri()
    deadline = time.monotonic() + args.master_wait
    while not rosgraph.is_master_online(master_uri=uri):  # init_node would block forever
        if time.monotonic() > deadline:
            print(
                f"rospomdp-dispatcher: no ROS master at {uri} after {args.master_wait:g} s",
                file=sys.stderr,
            )
            return 3
        time.sleep(0.05)
    root = logging.getLogger()
    level, handlers = root.level, list(root.handlers)
    rospy.init_node(args.node_name, argv=[sys.argv[0], *ros_args], disable_signals=True)
    # init_node points the root logger at $ROS_HOME/log; the request log stays on stderr
    # (docs/skill-mapping.md)
    root.setLevel(level)
    root.handlers[:] = handlers
    rospy.core.add_preshutdown_hook(_SHUTDOWN_REASONS.append)
    return None


def _serve(
    args: argparse.Namespace,
    mapping: object,
    token: str | None,
    crash_at: str | None,
    uri: str,
) -> int:
    import rospy

    from rospomdp.ros.keeper import KeeperClient, KeeperError

    journal = args.journal or default_journal(args.port)
    os.makedirs(os.path.dirname(os.path.abspath(journal)), exist_ok=True)
    try:  # the process that calls the services and keeps their outcomes (see keeper.py)
        keeper = KeeperClient(
            os.path.abspath(args.mapping),
            journal + ".outcomes",
            f"{args.node_name}_keeper_{os.getpid()}",
            args.srv_dir,
        )
    except KeeperError as e:
        print(f"rospomdp-dispatcher: {args.mapping}: {e}", file=sys.stderr)
        rospy.signal_shutdown("bad mapping")
        return 2
    try:
        return _serve_with(args, mapping, token, crash_at, uri, journal, keeper)
    finally:
        keeper.close()


def _serve_with(
    args: argparse.Namespace,
    mapping: object,
    token: str | None,
    crash_at: str | None,
    uri: str,
    journal: str,
    keeper: KeeperClient,
) -> int:
    import rospy

    from rospomdp.ros.server import RATE, DispatcherServer, ListenRefused

    try:
        server = DispatcherServer(
            mapping,  # type: ignore[arg-type]
            _no_local_calls,
            args.host,
            args.port,
            token,
            journal,
            health=lambda: _ros_health() or _keeper_health(keeper),
            rate=args.rate if args.rate is not None else RATE,
            crash_at=crash_at,
            keeper=keeper,
        )
    except ValueError as e:
        print(f"rospomdp-dispatcher: ROSPOMDP_CRASH_AT: {e}", file=sys.stderr)
        rospy.signal_shutdown("bad arguments")
        return 2
    except (ListenRefused, OSError) as e:
        print(
            f"rospomdp-dispatcher: cannot listen on {args.host}:{args.port}: {e}", file=sys.stderr
        )
        rospy.signal_shutdown("cannot listen")
        return 4

    legacy_server = None
    if args.legacy_port is not None:
        from rospomdp.ros.legacy_server import LegacyServer

        try:
            legacy_server = LegacyServer(
                mapping,  # type: ignore[arg-type]
                _keeper_caller(keeper),
                port=args.legacy_port,
            )
        except (ListenRefused, OSError) as e:
            print(f"rospomdp-dispatcher: cannot listen on legacy port {args.legacy_port}: {e}",
                  file=sys.stderr)  # fmt: skip
            server.stop()
            rospy.signal_shutdown("cannot listen")
            return 4
        legacy_server.start()
        print(f"rospomdp-dispatcher: legacy protocol on 127.0.0.1:{legacy_server.address[1]}",
              flush=True)  # fmt: skip

    def _stop(signum: int, _frame: object) -> None:
        log.info("signal %d: stopping", signum)
        server.stop()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    host, port = server.address
    print(
        f"rospomdp-dispatcher: listening on tcp://{host}:{port} "
        f"({len(mapping.actions)} actions, ROS master {uri}, journal {journal})",  # type: ignore[attr-defined]
        flush=True,
    )
    try:
        server.serve_forever()
    finally:
        server.stop()
        if legacy_server is not None:
            legacy_server.stop()
        rospy.signal_shutdown("dispatcher stopped")
    if server.failure is not None:
        print(f"rospomdp-dispatcher: {server.failure}", file=sys.stderr)
        return 5
    return 0


_SHUTDOWN_REASONS: list[str] = []


def _keeper_health(keeper: KeeperClient) -> str | None:
    if keeper.alive():
        return None
    return f"the call keeper exited (code {keeper.proc.returncode}); see its log above"


def _no_local_calls(spec: ActionSpec, binding: dict[str, str], timeout: float) -> CallResult:
    raise RuntimeError("every call goes through the call keeper")


def _keeper_caller(
    keeper: KeeperClient,
) -> Callable[[ActionSpec, dict[str, str], float], CallResult]:
    """A ``Caller`` for the legacy listener: the original protocol has no request ids, so each
    call gets a fresh one for the keeper's record."""
    import uuid

    def call(spec: ActionSpec, binding: dict[str, str], timeout: float) -> CallResult:
        return keeper.call(f"legacy-{uuid.uuid4().hex}", spec, binding, timeout)

    return call


def _ros_health() -> str | None:
    """Why the dispatcher cannot go on, if the ROS node died under it (e.g. the master shut it
    down because another node registered under the same name)."""
    import rospy

    if rospy.is_shutdown():
        why = _SHUTDOWN_REASONS[0] if _SHUTDOWN_REASONS else "no reason given"
        return f"the ROS node was shut down ({why})"
    return None


if __name__ == "__main__":
    sys.exit(main())
