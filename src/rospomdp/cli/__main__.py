"""``python -m rospomdp.cli``: the same as the ``rospomdp`` executable."""

from rospomdp.cli.app import console

console()
