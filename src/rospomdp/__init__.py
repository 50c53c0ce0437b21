"""rospomdp: online POMDP planning for ROS robots described by PLPs or RDDL.

This package's ``__init__`` imports nothing heavy on purpose: ``python3 -m rospomdp.ros`` must
run under a robot's system Python that has rospy and nothing else (see DESIGN §1).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("rospomdp")
except PackageNotFoundError:  # running from a source tree (e.g. the dispatcher on a robot)
    __version__ = "0+unknown"
