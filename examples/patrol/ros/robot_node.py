#!/usr/bin/env python3
"""The simulated patrol rover: ARMadillo's robot node (examples/armadillo/ros/robot_node.py,
model-independent) serving examples/patrol/ros/mapping.yaml on a true world of the patrol
model; the same options.

    python examples/patrol/ros/robot_node.py --world 1 --time-scale 0.01
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "armadillo" / "ros"))

import robot_node  # noqa: E402  (the ARMadillo node, found through the path above)


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if "--model" not in args:
        args = ["--model", str(HERE.parent), *args]
    if "--mapping" not in args:
        args += ["--mapping", str(HERE / "mapping.yaml")]
    if "--node-name" not in args:
        args += ["--node-name", "patrol_sim"]
    return robot_node.main(args)


if __name__ == "__main__":
    sys.exit(main())
