"""The call keeper: the process that makes the dispatcher's ROS service calls and keeps their
outcomes, so that no outcome is lost when the dispatcher dies mid-call.

A ROS service call cannot be asked again: if the process waiting for the answer dies, the
answer is gone although the robot acted. So the dispatcher does not call services itself. It
starts one keeper (``python3 -m rospomdp.ros.keeper``, its own ROS node, its own session so
that a signal to the dispatcher's process group does not reach it) and hands it each call over
a pipe. The keeper appends ``accepted`` (with its pid) and, when the robot answers,
``outcome`` records to the outcomes file (``<journal>.outcomes``, each line fsynced before
the answer goes back to the dispatcher). When its input pipe closes (the dispatcher stopped or
died), it finishes the calls in progress, records them and exits.

A restarted dispatcher reads the outcomes file: an interrupted request whose outcome is there
gets that outcome (the robot's real answer); one whose keeper is still alive is waited for;
only a request whose keeper died too (a machine crash, a kill of both) is really unknown.
Standard library + rospy only.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from pathlib import Path
from typing import Any

from rospomdp.ros.caller import CallResult
from rospomdp.ros.mapping import ActionSpec

log = logging.getLogger(__name__)

READY = "keeper ready"
#: seconds the dispatcher waits for the keeper beyond a call's own timeout and service wait
MARGIN = 5.0


class KeeperError(Exception):
    """The keeper could not start (bad mapping, no ROS); the message has its output."""


def _result_dict(r: CallResult) -> dict[str, Any]:
    return {
        "status": r.status,
        "observation": r.observation,
        "duration": r.duration,
        "detail": r.detail,
        "raw": r.raw,
        "feedback": r.feedback,
        "progress": r.progress,
        "events": list(r.events),
    }


def _from_dict(d: dict[str, Any]) -> CallResult:
    return CallResult(
        str(d["status"]),
        d.get("observation"),
        float(d.get("duration", 0.0)),
        str(d.get("detail", "")),
        d.get("raw"),
        int(d.get("feedback") or 0),
        d.get("progress"),
        tuple(e for e in d.get("events") or () if isinstance(e, dict)),
    )


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # a zombie (dead, not yet reaped) is not alive, nor is another program that got the pid
    try:
        with open(f"/proc/{pid}/stat") as f:
            if f.read().rsplit(")", 1)[1].split()[0] == "Z":
                return False
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return b"rospomdp.ros.keeper" in f.read()
    except OSError:
        return not os.path.isdir("/proc")  # no /proc: trust kill(pid, 0)


class Outcomes:
    """The outcomes file of all keepers of one journal: ``accepted`` and ``outcome`` records."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def read(self) -> tuple[set[int], dict[str, int], dict[str, dict[str, Any]]]:
        """(pids of every keeper, request id -> pid of the keeper that accepted it,
        request id -> outcome)."""
        keepers: set[int] = set()
        accepted: dict[str, int] = {}
        done: dict[str, dict[str, Any]] = {}
        try:
            lines = self.path.read_text(encoding="utf-8").splitlines()
        except FileNotFoundError:
            return keepers, accepted, done
        for line in lines:
            try:
                rec = json.loads(line)
                if rec["event"] == "keeper":
                    keepers.add(int(rec["pid"]))
                    continue
                rid = str(rec["id"])
                if rec["event"] == "accepted":
                    accepted[rid] = int(rec["pid"])
                elif rec["event"] == "outcome":
                    done[rid] = dict(rec["result"])
            except (ValueError, KeyError, TypeError):
                continue  # a torn last line
        return keepers, accepted, done

    def state(self, rid: str, current: int | None = None) -> tuple[str, dict[str, Any] | None]:
        """What became of request ``rid`` handed to an earlier keeper (not ``current``):

        * ``("done", result)``: the robot's answer, recorded;
        * ``("running", None)``: a keeper that took it, or that may still read it from its
          input pipe, is alive: ask again later;
        * ``("never", None)``: no keeper took it and none is left that could: the robot's
          service was not called, so it may run now;
        * ``("lost", None)``: a keeper took it and died without an answer (killed as well):
          whether the robot acted is unknown.
        """
        keepers, accepted, done = self.read()
        if rid in done:
            return "done", done[rid]
        pid = accepted.get(rid)
        if pid is not None:
            return ("running" if _pid_alive(pid) else "lost"), None
        if any(_pid_alive(k) for k in keepers if k != current):
            return "running", None
        return "never", None


class KeeperClient:
    """The dispatcher's side: starts the keeper and sends it calls; ``call`` has the
    ``Caller`` signature plus the request id."""

    def __init__(
        self,
        mapping_path: str,
        outcomes: str | Path,
        node_name: str,
        srv_dir: str | None = None,
        python: str = sys.executable,
        start_timeout: float = 60.0,
    ):
        self.outcomes = Outcomes(outcomes)
        cmd = [python, "-m", "rospomdp.ros.keeper", "--mapping", mapping_path,
               "--outcomes", str(outcomes), "--node-name", node_name]  # fmt: skip
        if srv_dir:
            cmd += ["--srv-dir", srv_dir]
        self.proc = subprocess.Popen(
            cmd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            start_new_session=True,  # a signal to the dispatcher's group must not cut a call
        )
        self._futures: dict[str, Future] = {}
        self._lock = threading.Lock()
        self._wlock = threading.Lock()
        assert self.proc.stdout is not None
        deadline = time.monotonic() + start_timeout
        ready = threading.Event()
        first: list[bytes] = []

        def wait_ready() -> None:
            assert self.proc.stdout is not None
            first.append(self.proc.stdout.readline())
            ready.set()

        threading.Thread(target=wait_ready, daemon=True).start()
        if not ready.wait(max(0.0, deadline - time.monotonic())) or READY not in first[0].decode(
            errors="replace"
        ):
            self.proc.kill()
            code = self.proc.wait(10)
            raise KeeperError(f"the call keeper did not start (exit code {code})")
        threading.Thread(target=self._read, name="keeper-reader", daemon=True).start()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                rec = json.loads(line)
                rid = str(rec["id"])
                result = _from_dict(rec["result"])
            except (ValueError, KeyError, TypeError):
                log.error("keeper sent an unreadable line: %r", line[:200])
                continue
            with self._lock:
                fut = self._futures.pop(rid, None)
            if fut is not None:
                fut.set_result(result)
        with self._lock:  # the keeper is gone: every waiting call learns it
            for rid, fut in self._futures.items():
                fut.set_exception(KeeperError(f"the call keeper exited during {rid}"))
            self._futures.clear()

    def call(
        self, rid: str, spec: ActionSpec, binding: dict[str, str], timeout: float
    ) -> CallResult:
        """Hand the call to the keeper and wait for its answer (bounded by the call's timeout,
        its service wait and ``MARGIN``)."""
        t0 = time.monotonic()
        fut: Future = Future()
        with self._lock:
            self._futures[rid] = fut
        line = json.dumps(
            {"id": rid, "action": spec.name, "binding": binding, "timeout": timeout}
        ).encode()
        try:
            with self._wlock:
                assert self.proc.stdin is not None
                self.proc.stdin.write(line + b"\n")
                self.proc.stdin.flush()
        except (BrokenPipeError, OSError) as e:
            with self._lock:
                self._futures.pop(rid, None)
            return CallResult("unavailable", None, 0.0, f"the call keeper is gone: {e}")
        try:
            return fut.result(timeout=timeout + spec.wait + MARGIN)
        except FutureTimeout:
            return CallResult(
                "timeout", None, time.monotonic() - t0, "the call keeper did not answer in time"
            )
        except KeeperError as e:
            return CallResult("error", None, time.monotonic() - t0, str(e))

    def cancel(self, rid: str) -> None:
        """Ask the keeper to stop ``rid``'s action goal (a service call cannot be stopped); its
        outcome is still recorded."""
        try:
            with self._wlock:
                assert self.proc.stdin is not None
                self.proc.stdin.write(json.dumps({"cancel": rid}).encode() + b"\n")
                self.proc.stdin.flush()
        except (BrokenPipeError, OSError, ValueError) as e:
            log.warning("cannot pass the cancel of %s to the call keeper: %s", rid, e)

    def close(self, timeout: float = 10.0) -> None:
        """Close its input: it finishes the calls in progress, then exits."""
        try:
            if self.proc.stdin is not None:
                self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            log.warning("the call keeper is still finishing a call; leaving it to end")


# ---- the keeper process ------------------------------------------------------------------
def _serve(caller: Any, mapping: Any, outcomes: Path) -> None:
    wlock = threading.Lock()
    out = sys.stdout.buffer
    fh = open(outcomes, "a", encoding="utf-8")
    threads: list[threading.Thread] = []
    cancels: dict[str, threading.Event] = {}

    def record(rec: dict[str, Any]) -> None:
        with wlock:
            fh.write(json.dumps(rec, separators=(",", ":")) + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    record({"event": "keeper", "pid": os.getpid(), "t": time.time()})

    def answer(rec: dict[str, Any]) -> None:
        with wlock:
            try:
                out.write(json.dumps(rec, separators=(",", ":")).encode() + b"\n")
                out.flush()
            except (BrokenPipeError, OSError):
                pass  # the dispatcher is gone; the outcome is on disk for its successor

    def run(rid: str, spec: ActionSpec, binding: dict[str, str], timeout: float) -> None:
        try:
            r = caller.call(spec, binding, timeout, cancels[rid])
        except Exception as e:
            log.exception("call %s failed", rid)
            r = CallResult("error", None, 0.0, f"keeper error: {type(e).__name__}: {e}")
        rec = {"event": "outcome", "id": rid, "result": _result_dict(r), "t": time.time()}
        record(rec)
        answer(rec)
        cancels.pop(rid, None)

    for line in sys.stdin.buffer:
        try:
            req = json.loads(line)
            if "cancel" in req:
                ev = cancels.get(str(req["cancel"]))
                if ev is not None:
                    log.info("cancelling %s", req["cancel"])
                    ev.set()
                continue
            rid = str(req["id"])
            spec = mapping.actions[str(req["action"])]
            binding = {str(k): str(v) for k, v in dict(req["binding"]).items()}
            timeout = float(req["timeout"])
        except (ValueError, KeyError, TypeError) as e:
            log.error("unreadable request from the dispatcher: %s", e)
            continue
        record({"event": "accepted", "id": rid, "pid": os.getpid(), "t": time.time()})
        cancels[rid] = threading.Event()
        t = threading.Thread(target=run, args=(rid, spec, binding, timeout), daemon=True)
        t.start()
        threads.append(t)
        threads = [x for x in threads if x.is_alive()]
    log.info(
        "dispatcher gone: finishing %d call(s) in progress", sum(t.is_alive() for t in threads)
    )
    for t in threads:
        t.join()
    fh.close()


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rospomdp-keeper", description=__doc__.split("\n")[0])
    p.add_argument("--mapping", required=True)
    p.add_argument("--outcomes", required=True)
    p.add_argument("--node-name", required=True)
    p.add_argument("--srv-dir", default=None)
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")  # fmt: skip
    # stopping is the dispatcher's decision (it closes our input); a terminal's Ctrl-C or a
    # SIGTERM must not cut a call in progress
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    import rospy

    from rospomdp.ros.caller import RosCaller
    from rospomdp.ros.mapping import MappingError, load_mapping
    from rospomdp.ros.srvgen import ServiceTypeError

    try:
        mapping = load_mapping(args.mapping)
    except MappingError as e:
        print(f"rospomdp-keeper: {e}", file=sys.stderr)
        return 2
    root = logging.getLogger()
    level, handlers = root.level, list(root.handlers)
    rospy.init_node(args.node_name, disable_signals=True)
    root.setLevel(level)
    root.handlers[:] = handlers
    with tempfile.TemporaryDirectory(prefix="rospomdp_srv_") as tmp:
        try:
            caller = RosCaller(mapping, args.srv_dir or tmp)
        except ServiceTypeError as e:
            print(f"rospomdp-keeper: {args.mapping}: {e}", file=sys.stderr)
            rospy.signal_shutdown("bad mapping")
            return 2
        print(READY, flush=True)
        _serve(caller, mapping, Path(args.outcomes))
    rospy.signal_shutdown("keeper done")
    return 0


if __name__ == "__main__":
    sys.exit(main())
