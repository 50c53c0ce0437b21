"""Where the original ROS-POMDP / PLP reference files are: ``$ROSPOMDP_REFERENCE_PLP``, else a
``shared/reference/plp`` folder beside the checkout or one of its ancestors (the team's layout
puts the checkout next to ``shared/``). Tests that need them skip, saying so, when neither holds.
"""

from __future__ import annotations

import os
from pathlib import Path

ENV_VAR = "ROSPOMDP_REFERENCE_PLP"
ROOT = Path(__file__).resolve().parents[1]


def reference_plp() -> Path:
    """The reference folder (it may not exist: check ``is_dir()``)."""
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR]).expanduser().resolve()
    for parent in ROOT.parents:
        candidate = parent / "shared" / "reference" / "plp"
        if candidate.is_dir():
            return candidate
    return ROOT.parent / "shared" / "reference" / "plp"


REF = reference_plp()
