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
from collections.abc import Sequence

from rospomdp.protocol.wire import DEFAULT_PORT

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
        help="append-only file of request ids and results; lets a restarted dispatcher "
        "replay results and detect actions cut off mid-way",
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
        help="where to generate custom .srv modules (default: a temporary folder)",
    )
    p.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(
        level=args.log_level,
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    from rospomdp.ros.mapping import MappingError, load_mapping
    from rospomdp.ros.server import DispatcherServer, ListenRefused, is_loopback

    token = args.token or os.environ.get("ROSPOMDP_TOKEN") or None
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
    rospy.init_node(args.node_name, disable_signals=True)
    rospy.core.add_preshutdown_hook(_SHUTDOWN_REASONS.append)

    from rospomdp.ros.caller import RosCaller
    from rospomdp.ros.srvgen import ServiceTypeError

    try:
        caller = RosCaller(mapping, args.srv_dir)
    except ServiceTypeError as e:
        print(f"rospomdp-dispatcher: {args.mapping}: {e}", file=sys.stderr)
        rospy.signal_shutdown("bad mapping")
        return 2
    try:
        server = DispatcherServer(
            mapping, caller.call, args.host, args.port, token, args.journal, health=_ros_health
        )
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
            legacy_server = LegacyServer(mapping, caller.call, port=args.legacy_port)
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
        f"({len(mapping.actions)} actions, ROS master {uri})",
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
