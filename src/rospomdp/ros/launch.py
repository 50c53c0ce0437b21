"""Start the ROS side for a demo or a test.

``launch_armadillo`` runs ``roslaunch rospomdp_armadillo armadillo.launch`` (the ROS packages
in ``ros/rospomdp`` and ``examples/armadillo/ros``): roslaunch starts a rosmaster on a free
loopback port, the simulated robot node and the dispatcher with their settings as private
parameters, exactly as a ROS user would. ``RosMaster``, ``start_robot`` and
``start_dispatcher`` start one process each, for tests that kill and restart a single node.

Planner-side only (the dispatcher never imports this). It keeps to what rospy needs here: a fresh
free port per master (a master on a busy port stays alive talking to nobody), ``ROS_IP`` =
127.0.0.1 and no ``ROS_HOSTNAME``, a temporary ``ROS_HOME``, and a readiness wait with a
deadline and a liveness check for every child.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import logging
import os
import selectors
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

_PR_SET_PDEATHSIG = 1
try:  # loaded before any fork: the child only calls into it
    _LIBC: ctypes.CDLL | None = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
except OSError:  # not Linux: children are still stopped by stop() and terminate_on_signals
    _LIBC = None


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM it when the launching process dies, even by SIGKILL
    (Linux prctl PR_SET_PDEATHSIG); exit at once if that already happened."""
    parent = os.getppid()
    if _LIBC is not None:
        _LIBC.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent:
        os._exit(1)


def _preexec() -> Any:
    """``_die_with_parent`` for children launched from the main thread. The kernel sends the
    signal when the launching *thread* ends, so a child started from another thread (a
    test's restart timer) would be stopped at once; those rely on ``stop()`` alone."""
    return _die_with_parent if threading.current_thread() is threading.main_thread() else None


@contextlib.contextmanager
def terminate_on_signals() -> Iterator[None]:
    """Turn SIGTERM and SIGHUP into ``SystemExit(128 + signum)`` in the main thread, so the
    ``with`` blocks inside stop their children and remove their folders; later signals are
    ignored while that cleanup runs. The previous handlers are restored on exit."""
    sigs = (signal.SIGTERM, signal.SIGHUP)
    old = {s: signal.getsignal(s) for s in (*sigs, signal.SIGINT)}  # the handler ignores SIGINT too

    def handler(signum: int, _frame: object) -> None:
        for s in (*sigs, signal.SIGINT):
            signal.signal(s, signal.SIG_IGN)
        log.warning("signal %d: stopping the ROS processes", signum)
        raise SystemExit(128 + signum)

    for s in sigs:
        signal.signal(s, handler)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


SRC = Path(__file__).resolve().parents[2]  # .../src
#: the folder holding the ``rospomdp`` ROS package (a ROS_PACKAGE_PATH entry)
ROS_PACKAGES = SRC.parent / "ros"
SYSTEM_PYTHON = "/usr/bin/python3"


class LaunchError(Exception):
    """A ROS-side process did not start; the message says which and why (with its output)."""


def free_port() -> int:
    """A TCP port that was free on 127.0.0.1 a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Child:
    """A child process started in its own session (so its whole group can be stopped)."""

    name: str
    proc: subprocess.Popen
    log_path: Path | None = None
    info: dict[str, str] = field(default_factory=dict)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> int | None:
        """SIGTERM the child's group, SIGKILL after ``timeout``; returns the exit code."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.kill()
        return self.proc.poll()

    def kill(self) -> None:
        """SIGKILL at once (a crash, as far as the child can tell)."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait(10)

    def output(self) -> str:
        if self.log_path is not None and self.log_path.exists():
            return self.log_path.read_text(errors="replace")[-4000:]
        return ""


def ros_env(
    master_uri: str, ros_home: str, extra_pythonpath: list[str] | None = None
) -> dict[str, str]:
    """The environment every ROS child gets (loopback only, its own ROS_HOME)."""
    env = dict(os.environ)
    env.update(ROS_MASTER_URI=master_uri, ROS_IP="127.0.0.1", ROS_HOME=ros_home)
    env.pop("ROS_HOSTNAME", None)
    paths = [str(SRC), *(extra_pythonpath or [])]
    env["PYTHONPATH"] = os.pathsep.join(paths)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _spawn(name: str, cmd: list[str], env: dict[str, str], logdir: Path) -> Child:
    logdir.mkdir(parents=True, exist_ok=True)
    log_path = logdir / f"{name}.log"
    out = open(log_path, "ab")
    try:
        proc = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=out,
            env=env,
            start_new_session=True,
            preexec_fn=_preexec(),
        )
    finally:
        out.close()
    log.info("started %s (pid %d): %s", name, proc.pid, " ".join(cmd))
    return Child(name, proc, log_path)


def wait_line(child: Child, prefix: str, timeout: float) -> str:
    """The first stdout line of ``child`` containing ``prefix``; LaunchError on exit or timeout."""
    return wait_lines(child, [prefix], timeout)[prefix]


def wait_lines(
    child: Child, prefixes: list[str], timeout: float, stop_timeout: float = 2.0
) -> dict[str, str]:
    """For each of ``prefixes``, the first stdout line of ``child`` containing it (in any
    order); LaunchError (after stopping the child, SIGKILL after ``stop_timeout``) on its exit
    or at the deadline."""
    assert child.proc.stdout is not None
    sel = selectors.DefaultSelector()
    sel.register(child.proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout
    buf = b""
    found: dict[str, str] = {}
    try:
        while time.monotonic() < deadline:
            if not sel.select(timeout=max(0.0, min(0.2, deadline - time.monotonic()))):
                if child.proc.poll() is not None:
                    break
                continue
            chunk = os.read(child.proc.stdout.fileno(), 4096)
            if not chunk:
                child.proc.wait(5)
                break
            buf += chunk
            for line in buf.decode(errors="replace").splitlines():
                for prefix in prefixes:
                    if prefix in line and prefix not in found:
                        found[prefix] = line
            if len(found) == len(prefixes):
                return found
    finally:
        sel.close()
    child.stop(stop_timeout)
    missing = "', '".join(p for p in prefixes if p not in found)
    raise LaunchError(
        f"{child.name} did not report '{missing}' within {timeout:g} s "
        f"(exit code {child.proc.poll()}); its log:\n{child.output()}"
    )


def drain(child: Child) -> None:
    """Copy the rest of ``child``'s stdout into its log file from a daemon thread, so a chatty
    child never blocks on a full pipe once nobody waits for its lines."""
    out, path = child.proc.stdout, child.log_path
    if out is None or path is None:
        return

    def copy() -> None:
        with open(path, "ab") as f:
            for chunk in iter(lambda: os.read(out.fileno(), 4096), b""):
                f.write(chunk)
                f.flush()

    threading.Thread(target=copy, name=f"drain-{child.name}", daemon=True).start()


@dataclass
class RosMaster:
    """A rosmaster on a fresh loopback port with its own ROS_HOME."""

    uri: str
    port: int
    home: str
    child: Child
    #: the home is a temporary folder made by ``start``: ``stop`` removes it
    owns_home: bool = False

    @classmethod
    def start(cls, timeout: float = 15.0, home: str | None = None) -> RosMaster:
        exe = shutil.which("rosmaster")
        if exe is None:
            raise LaunchError(
                "rosmaster is not installed (Debian: apt-get install python3-rosmaster)"
            )
        import rosgraph  # Debian's; importable from the venv via scripts/setup.sh's .pth

        port = free_port()
        uri = f"http://127.0.0.1:{port}"
        owns = home is None
        home = home or tempfile.mkdtemp(prefix="rospomdp_roshome_")
        env = ros_env(uri, home)
        proc = subprocess.Popen(
            [exe, "--core", "-p", str(port)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
            preexec_fn=_preexec(),
        )
        child = Child("rosmaster", proc, Path(home) / "log" / "master.log")
        deadline = time.monotonic() + timeout
        while not rosgraph.is_master_online(master_uri=uri):
            if proc.poll() is not None or time.monotonic() > deadline:
                child.stop(2)
                out = child.output()
                if owns:
                    shutil.rmtree(home, ignore_errors=True)
                raise LaunchError(f"rosmaster on port {port} did not come up: {out}")
            time.sleep(0.02)
        log.info("rosmaster up at %s", uri)
        return cls(uri, port, home, child, owns)

    def env(self, extra_pythonpath: list[str] | None = None) -> dict[str, str]:
        return ros_env(self.uri, self.home, extra_pythonpath)

    def stop(self) -> None:
        self.child.stop()
        if self.owns_home:
            shutil.rmtree(self.home, ignore_errors=True)


def start_dispatcher(
    master: RosMaster,
    mapping: str | Path,
    *,
    port: int | None = None,
    host: str = "127.0.0.1",
    token: str | None = None,
    journal: str | Path | None = None,
    python: str = SYSTEM_PYTHON,
    logdir: str | Path | None = None,
    timeout: float = 30.0,
    extra_args: list[str] | None = None,
    node_name: str | None = None,
    extra_env: dict[str, str] | None = None,
) -> Child:
    """``python -m rospomdp.ros --mapping ...`` with only ``src`` on PYTHONPATH (the robot's
    system Python by default). ``child.info['url']`` is the ``tcp://`` URL once it listens.
    Without ``journal`` the dispatcher journals to its default place under the master's
    ``ROS_HOME`` (one journal per port, so a restart on the same port finds it).

    The node is named ``rospomdp_dispatcher_<port>`` unless told otherwise: ROS shuts down a
    node when another registers under the same name."""
    port = free_port() if port is None else port
    cmd = [
        python,
        "-m",
        "rospomdp.ros",
        "--mapping",
        str(mapping),
        "--host",
        host,
        "--port",
        str(port),
    ]
    cmd += ["--node-name", node_name or f"rospomdp_dispatcher_{port}"]
    if journal is not None:
        cmd += ["--journal", str(journal)]
    cmd += extra_args or []
    env = master.env()
    if python == SYSTEM_PYTHON:  # keep the venv's site-packages out: prove stdlib + rospy suffice
        env.pop("VIRTUAL_ENV", None)
    if token is not None:
        env["ROSPOMDP_TOKEN"] = token
    env.update(extra_env or {})
    child = _spawn("dispatcher", cmd, env, Path(logdir or master.home))
    line = wait_line(child, "listening on tcp://", timeout)
    child.info["url"] = line.split("listening on ", 1)[1].split()[0]
    child.info["port"] = str(port)
    return child


def start_robot(
    master: RosMaster,
    model_dir: str | Path,
    *,
    world: int | None = None,
    seed: int = 0,
    python: str = sys.executable,
    logdir: str | Path | None = None,
    timeout: float = 60.0,
    extra_args: list[str] | None = None,
) -> Child:
    """The simulated ARMadillo robot node (examples/armadillo/ros/robot_node.py) serving the
    model's skills as ROS services; it prints 'robot ready' once every service is advertised."""
    script = Path(model_dir) / "ros" / "robot_node.py"
    cmd = [python, str(script), "--model", str(model_dir), "--seed", str(seed)]
    cmd += ["--node-name", f"armadillo_sim_{uuid.uuid4().hex[:8]}"]
    if world is not None:
        cmd += ["--world", str(world)]
    cmd += extra_args or []
    child = _spawn("robot", cmd, master.env(), Path(logdir or master.home))
    wait_line(child, "robot ready", timeout)
    return child


@dataclass
class RosStack:
    """A running ``roslaunch`` of the ARMadillo example: its master, robot node and dispatcher.
    ``url`` is the executor URL; ``env()`` the environment a ROS client of it needs."""

    launch: Child
    master_uri: str
    home: str
    url: str

    def env(self) -> dict[str, str]:
        return ros_env(self.master_uri, self.home)

    def stop(self) -> None:
        """roslaunch's own shutdown (SIGINT to each node, escalating after 15 s), then the
        temporary ROS_HOME goes."""
        try:
            self.launch.stop(timeout=40.0)
        finally:
            shutil.rmtree(self.home, ignore_errors=True)

    def __enter__(self) -> RosStack:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def package_path(model_dir: str | Path) -> str:
    """ROS_PACKAGE_PATH for the example's launch: the ``rospomdp`` package's folder and the
    model folder (whose ``ros/`` is the example's package), before any the caller has."""
    parts = [str(ROS_PACKAGES), str(Path(model_dir).resolve())]
    if os.environ.get("ROS_PACKAGE_PATH"):
        parts.append(os.environ["ROS_PACKAGE_PATH"])
    return os.pathsep.join(parts)


def launch_armadillo(
    model_dir: str | Path,
    *,
    world: int | None = None,
    seed: int = 0,
    mapping: str | Path | None = None,
    journal: str | Path | None = None,
    dispatcher_python: str = SYSTEM_PYTHON,
    time_scale: float | None = None,
    token: str | None = None,
    timeouts: dict[str, float] | None = None,
    trace: str | Path | None = None,
    bag: str | Path | None = None,
    timeout: float = 90.0,
) -> RosStack:
    """``roslaunch rospomdp_armadillo armadillo.launch``: a rosmaster on a free loopback port,
    the simulated robot (true world ``world``: 1 = can in the corridor, 2 = outside lab 211,
    None = sampled; this Python) and the dispatcher (``dispatcher_python``) on the example's
    mapping (or ``mapping``, which the robot then serves too, e.g. ``ros/mapping_action.yaml``:
    navigation as an action server whose runs take the PLP runtime times ``time_scale``), with
    ``timeouts`` as per-action deadlines; with ``bag``, ``rosbag record`` of the planner's
    ``/rospomdp/*`` topics into that file until the stack stops. Every setting reaches the nodes as a launch argument,
    hence a private parameter."""
    exe = shutil.which("roslaunch")
    if exe is None:
        raise LaunchError("roslaunch is not installed (Debian: apt-get install python3-roslaunch)")
    model_dir = Path(model_dir).resolve()
    if not (model_dir / "ros" / "package.xml").is_file():
        raise LaunchError(f"{model_dir}/ros is not a ROS package (no package.xml)")
    port, dport = free_port(), free_port()
    uri = f"http://127.0.0.1:{port}"
    home = tempfile.mkdtemp(prefix="rospomdp_roshome_")
    env = ros_env(uri, home)
    env["ROS_PACKAGE_PATH"] = package_path(model_dir)
    if dispatcher_python == SYSTEM_PYTHON:  # keep the venv's packages out of the dispatcher
        env.pop("VIRTUAL_ENV", None)
    if token is not None:  # the environment, not the command line everyone can read
        env["ROSPOMDP_TOKEN"] = token
    settings: dict[str, object] = {
        "world": world or 0,
        "seed": seed,
        "port": dport,
        "python": sys.executable,
        "dispatcher_python": dispatcher_python,
    }
    if mapping is not None:
        settings["mapping"] = Path(mapping).resolve()
    if time_scale is not None:
        settings["time_scale"] = float(time_scale)
    if journal is not None:
        settings["journal"] = Path(journal).resolve()
    if trace is not None:
        settings["trace"] = Path(trace).resolve()
    if bag is not None:
        settings["bag"] = Path(bag).resolve()
    if timeouts:
        settings["timeouts"] = "{" + ", ".join(f"{k}: {v:g}" for k, v in timeouts.items()) + "}"
    cmd = [exe, "-p", str(port), "rospomdp_armadillo", "armadillo.launch"]
    cmd += [f"{k}:={v}" for k, v in settings.items()]
    try:
        child = _spawn("roslaunch", cmd, env, Path(home))
        lines = wait_lines(child, ["robot ready", "listening on tcp://"], timeout, 40.0)
    except BaseException:
        shutil.rmtree(home, ignore_errors=True)
        raise
    drain(child)
    url = lines["listening on tcp://"].split("listening on ", 1)[1].split()[0]
    stack = RosStack(child, uri, home, url)
    if bag is not None:
        try:
            _wait_recording(stack, timeout)
        except BaseException:
            stack.stop()
            raise
    return stack


#: the planner's topics (``rospomdp.ros.topics``), as ``armadillo.launch`` records them
RECORDED = ("/rospomdp/belief", "/rospomdp/action", "/rospomdp/observation", "/rospomdp/events")


def _wait_recording(stack: RosStack, timeout: float) -> None:
    """Until the launch's ``rosbag record`` has subscribed to every topic it records, so the
    bag holds the episode from its first message."""
    import rosgraph

    master = rosgraph.Master("/rospomdp_launch", master_uri=stack.master_uri)
    deadline = time.monotonic() + timeout
    while True:
        subs = {t: nodes for t, nodes in master.getSystemState()[1]}
        if all(subs.get(t) for t in RECORDED):
            return
        if not stack.launch.alive() or time.monotonic() > deadline:
            raise LaunchError(
                f"rosbag record did not subscribe to {', '.join(RECORDED)} within "
                f"{timeout:g} s; roslaunch's log:\n{stack.launch.output()}"
            )
        time.sleep(0.05)
