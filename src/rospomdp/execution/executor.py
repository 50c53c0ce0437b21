"""One interface for the simulated world and the real robot.

The planner hands an ``ActionCall`` (schema name + argument object names, exactly as the PLP's
execution parameters order them) to an ``Executor`` and gets an ``Outcome`` back. The
observation is a *symbol*: ``success``/``failure`` (Achieve), ``failure``/``observed_false``/
``observed_true`` (Observe), ``invalid`` (the skill found its preconditions unmet), or an RDDL
observation symbol. ``status`` says how the call ended; an outcome whose status is not ``ok``
carries no observation the belief may use.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Protocol

Status = Literal["ok", "timeout", "error", "unavailable", "cancelled", "stopped"]


@dataclass(frozen=True)
class ActionCall:
    schema: str
    args: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return f"{self.schema}({','.join(self.args)})" if self.args else self.schema


@dataclass(frozen=True)
class Outcome:
    observation: str | None
    duration: float = 0.0
    status: Status = "ok"
    detail: str = ""
    #: set by simulated worlds only: the reward and whether the goal/terminal was reached
    reward: float | None = None
    done: bool | None = None
    #: executor details; ``extra["monitor"]``: the skill's monitoring events (``event``
    #: ``runtime_overrun`` or ``stalled``, ``action``, ``detail``), see ``monitor_events``
    extra: dict = field(default_factory=dict)


def monitor_events(outcome: Outcome) -> list[dict]:
    """The monitoring events the dispatcher reported with this outcome (a skill stopped past
    its PLP runtime quantile, a stalled progress measure); empty for simulated worlds."""
    return [e for e in outcome.extra.get("monitor") or () if isinstance(e, dict)]


class Executor(Protocol):
    """Runs one action on the world and reports what was observed."""

    def execute(self, call: ActionCall, timeout: float | None = None) -> Outcome: ...

    def close(self) -> None: ...
