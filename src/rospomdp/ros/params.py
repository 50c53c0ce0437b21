"""Command-line flags and ROS private parameters as one set of settings (standard library only;
the parameters are read by the caller with rospy).

A ROS node started by roslaunch takes its settings from its private parameters (``<param>``
inside its ``<node>``); a person at a shell types flags. ``--rosparam`` nodes accept both: each
flag ``--foo-bar`` is the parameter ``~foo_bar``, and a flag given on the command line wins
over the parameter. ROS's own arguments (``__name:=x``, ``_param:=v``, remappings) are split
off before argparse sees the rest.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Sequence
from typing import Any


class ParamError(ValueError):
    """A private parameter has a value its flag would not accept; the message says which."""


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(flags for argparse, ROS arguments): every ``name:=value`` argument is ROS's."""
    flags = [a for a in argv if ":=" not in a]
    ros = [a for a in argv if ":=" in a]
    return flags, ros


def given_on_command_line(parser: argparse.ArgumentParser, flags: Iterable[str]) -> set[str]:
    """The ``dest`` of every option ``flags`` give (``--x v``, ``--x=v``, an abbreviation):
    ``flags`` parsed again with every default suppressed, so only what they set is there."""
    saved = [(a, a.default) for a in parser._actions]
    try:
        for a, _ in saved:
            a.default = argparse.SUPPRESS
        return set(vars(parser.parse_args(list(flags))))
    finally:
        for a, default in saved:
            a.default = default


def apply_params(
    parser: argparse.ArgumentParser,
    args: argparse.Namespace,
    params: dict[str, Any],
    given: set[str],
    *,
    unset: Sequence[Any] = ("",),
) -> list[str]:
    """Set ``args.<dest>`` from ``params[dest]`` for every option not in ``given``, converted
    and checked like the flag's text would be. A value in ``unset`` (the empty string a
    launch file's empty ``<arg>`` gives) leaves the flag's default. Returns the parameter
    names no flag has, for the caller to warn about."""
    actions = {a.dest: a for a in parser._actions if a.option_strings and a.dest != "help"}
    for name, value in params.items():
        a = actions.get(name)
        if a is None or name in given or _is_unset(value, unset):
            continue
        setattr(args, name, _convert(a, name, value))
    return sorted(k for k in params if k not in actions)


def _is_unset(value: Any, unset: Sequence[Any]) -> bool:
    return any(type(value) is type(u) and value == u for u in unset)


def _convert(a: argparse.Action, name: str, value: Any) -> Any:
    where = f"parameter ~{name}"
    if isinstance(a, argparse._StoreTrueAction | argparse._StoreFalseAction):
        if not isinstance(value, bool):
            raise ParamError(f"{where}: expected true or false, got {value!r}")
        return value
    if isinstance(a, argparse._AppendAction):  # a dict {k: v} is the flag given as k=v each
        if isinstance(value, dict):
            value = [f"{k}={v}" for k, v in value.items()]
        items = value if isinstance(value, list) else [value]
        return [_one(a, where, v) for v in items]
    return _one(a, where, value)


def _one(a: argparse.Action, where: str, value: Any) -> Any:
    if isinstance(value, dict | list) or isinstance(value, bool):
        raise ParamError(f"{where}: expected a single value, got {value!r}")
    kind = a.type if callable(a.type) else str
    try:
        out = kind(value if isinstance(value, str) or kind in (int, float) else str(value))
    except (TypeError, ValueError, argparse.ArgumentTypeError) as e:
        raise ParamError(f"{where}: {value!r} is not a valid {a.metavar or a.dest}: {e}") from e
    if kind is int and isinstance(value, float) and value != int(value):
        raise ParamError(f"{where}: expected a whole number, got {value!r}")
    if a.choices is not None and out not in a.choices:
        choices = ", ".join(map(str, a.choices))
        raise ParamError(f"{where}: {value!r} is not one of {choices}")
    return out


def private_params(rospy: Any) -> dict[str, Any]:
    """The node's private parameters (``~``) as a dict (after ``init_node``)."""
    name = rospy.get_name().rstrip("/") + "/"
    out: dict[str, Any] = {}
    for key in rospy.get_param_names():
        if key.startswith(name):
            rest = key[len(name) :]
            top = rest.split("/", 1)[0]
            if top not in out:
                out[top] = rospy.get_param(name + top)
    return out
