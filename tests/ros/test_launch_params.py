"""Flags and private parameters as one set of settings (``rospomdp.ros.params``), on the
dispatcher's real parser, and the dispatcher started by ``rosrun``-style arguments against a
real rosmaster."""

from __future__ import annotations

import subprocess

import pytest

from rospomdp.ros.__main__ import _parser
from rospomdp.ros.launch import ROS_PACKAGES, SYSTEM_PYTHON, free_port
from rospomdp.ros.params import ParamError, apply_params, given_on_command_line, split_ros_args

from .conftest import FAULTS


def _settings(argv, params):
    flags, ros = split_ros_args(argv)
    p = _parser()
    args = p.parse_args(flags)
    unknown = apply_params(p, args, params, given_on_command_line(p, flags))
    return args, ros, unknown


def test_parameters_fill_what_the_flags_leave_and_flags_win():
    args, ros, unknown = _settings(
        ["--port=1800", "__name:=disp", "_rate:=3", "--jour", "j.jsonl"],  # abbreviated
        {"port": 1900, "mapping": "m.yaml", "rate": 4, "journal": "other", "timeouts":
         {"pick": 12, "nav": 40.5}, "token": "", "colour": "red"},
    )  # fmt: skip
    assert ros == ["__name:=disp", "_rate:=3"]
    assert (args.port, args.mapping, args.rate, args.journal) == (1800, "m.yaml", 4.0, "j.jsonl")
    assert args.timeouts == ["pick=12", "nav=40.5"]
    assert args.token is None  # an empty launch argument leaves the default
    assert unknown == ["colour"]


@pytest.mark.parametrize(
    "params, words",
    [
        ({"port": "many"}, "parameter ~port: 'many' is not a valid"),
        ({"port": 1771.5}, "parameter ~port: expected a whole number"),
        ({"log_level": "LOUD"}, "parameter ~log_level: 'LOUD' is not one of DEBUG"),
        ({"rosparam": "yes"}, "parameter ~rosparam: expected true or false"),
        ({"host": ["a", "b"]}, "parameter ~host: expected a single value"),
    ],
)
def test_a_bad_parameter_is_named(params, words):
    with pytest.raises(ParamError, match=words):
        _settings([], params)


def test_rosrun_style_dispatcher_takes_private_parameters(ros_master, tmp_path):
    """``nodes/dispatcher _mapping:=FILE _port:=N`` (what ``rosrun rospomdp dispatcher`` runs)
    under the system Python: rospy sets the private parameters, the node reads them and
    listens on that port; a parameter naming no action stops it with exit code 2."""
    port = free_port()
    node = ROS_PACKAGES / "rospomdp" / "nodes" / "dispatcher"
    env = ros_master.env()
    env.pop("VIRTUAL_ENV", None)
    cmd = [SYSTEM_PYTHON, str(node), f"_mapping:={FAULTS}", f"_port:={port}",
           f"_journal:={tmp_path / 'j.jsonl'}", f"__name:=disp_{port}"]  # fmt: skip
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)  # fmt: skip
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert f"listening on tcp://127.0.0.1:{port}" in line, line + proc.stderr.read()
    finally:
        proc.terminate()
        proc.wait(30)
    bad = [*cmd[:-1], "_timeouts:={nope: 3}", f"__name:=disp_bad_{port}"]
    r = subprocess.run(bad, env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--timeout nope=3: no action 'nope' in the mapping" in r.stderr
