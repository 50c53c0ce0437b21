"""The ``rospomdp`` command, one module per group of subcommands.

* ``app`` — the parser, ``check``, the exit codes' meaning and ``main``/``console``;
* ``common`` — what every subcommand shares: exit codes, value types, status lines;
* ``plan`` — ``run``, ``eval``, ``demo``, ``convert``, ``ros`` and the planner flags (generated
  from the planners' config fields);
* ``report`` — ``report``, ``sweep`` and the ``--report`` / ``--backend`` flags;
* ``learn`` — ``learn`` and the ``--world-model`` / ``--learn-every`` flags.

Only this package prints or exits; the library under it logs and raises.
"""

from rospomdp.cli.app import build_parser, console, main

__all__ = ["build_parser", "console", "main"]
