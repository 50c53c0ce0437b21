"""``rospomdp-dispatcher`` / ``python3 -m rospomdp.ros``: the ROS dispatcher node.

Runs under the robot's system Python with rospy and nothing else (standard library + rospy).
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
    from rospomdp.ros.mapping import ActionSpec

log = logging.getLogger("rospomdp.ros")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rospomdp-dispatcher",
        description="Serve a skill mapping: execute planner actions as ROS service calls.",
    )
    p.add_argument("--mapping", required=True, help="skill-mapping file (.yaml/.yml/.json)")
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
    p.add_argument("--node-name", default="rospomdp_dispatcher", help="ROS node name")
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
    args = _parser().parse_args(argv)
    logging.basicConfig(
        level=args.log_level,
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    if args.port == 0 and args.journal is None:
        print(
            "rospomdp-dispatcher: --port 0 needs --journal FILE (the default journal is named "
            "after the port, so a restart could not find it)",
            file=sys.stderr,
        )
        return 2
    from rospomdp.ros.mapping import MappingError, load_mapping
    from rospomdp.ros.server import is_loopback

    token = args.token or os.environ.get("ROSPOMDP_TOKEN") or None
    if token and args.legacy_port is not None:
        print(
            "rospomdp-dispatcher: --legacy-port cannot be used with a token: the original "
            "protocol has no field for it, so any process on this machine could drive the robot "
            "without the token. Drop --token/ROSPOMDP_TOKEN (loopback only) to serve the "
            "original planner, or use protocol v1 (tcp://) with the token",
            file=sys.stderr,
        )
        return 2
    crash_at = os.environ.get("ROSPOMDP_CRASH_AT") or None
    if not is_loopback(args.host) and not token:
        print(
            f"rospomdp-dispatcher: refusing to listen on {args.host} without --token "
            "(a non-loopback address needs a shared token)",
            file=sys.stderr,
        )
        return 2
    try:
        mapping = load_mapping(args.mapping)
    except MappingError as e:
        print(f"rospomdp-dispatcher: {e}", file=sys.stderr)
        return 2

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
    rospy.init_node(args.node_name, disable_signals=True)
    # init_node points the root logger at $ROS_HOME/log; the request log stays on stderr
    # (docs/skill-mapping.md)
    root.setLevel(level)
    root.handlers[:] = handlers
    rospy.core.add_preshutdown_hook(_SHUTDOWN_REASONS.append)

    return _serve(args, mapping, token, crash_at, uri)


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
