#!/usr/bin/env bash
# Set up rospomdp on a fresh Debian 12 machine: Debian's ROS 1 packages (rospy is not on PyPI)
# and Chromium (the report tests open reports in it, headless), a virtual environment in .venv
# with the project, its dev tools and the Ray extra, and a .pth that makes the ROS modules (only
# those) importable from the venv. Safe to run again; it skips what is done.
set -euo pipefail
cd "$(dirname "$0")/.."
# python3-roslaunch (roslaunch, roscore, rosout) starts the ROS packages in ros/ and
# examples/armadillo/ros; python3-rosbag (rosbag record) and the rostopic/rosparam/rosnode CLIs
# are how a ROS user watches a run
ROS_PKGS="python3-rospy python3-rosmaster python3-std-srvs python3-genpy python3-actionlib python3-actionlib-msgs python3-roslaunch python3-rosbag python3-rostopic python3-rosparam python3-rosnode"
DEB_PKGS="$ROS_PKGS chromium"

if ! dpkg -s $DEB_PKGS >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then
    echo "setup: installing Debian packages: $DEB_PKGS"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $DEB_PKGS >/dev/null
  else
    echo "setup: warning: not root, cannot install $DEB_PKGS; ROS and browser tests will be skipped" >&2
  fi
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv with $($PY --version)"
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q -e ".[dev,ray]"

# Debian's ROS modules live in /usr/lib/python3/dist-packages (built for CPython 3.11, like the
# venv). Expose exactly the ones rospy needs through a symlink folder, so Debian's other
# packages do not shadow the venv's.
DIST=/usr/lib/python3/dist-packages
if [ -d "$DIST/rospy" ]; then
  LINKS=.venv/ros-modules
  mkdir -p "$LINKS"
  for m in catkin catkin_pkg genmsg genpy roscpp rosgraph rosgraph_msgs roslib rospkg rospy \
           std_msgs std_srvs rosmaster actionlib actionlib_msgs roslaunch rosparam rosnode rostopic \
           rosclean rosbag roslz4 Cryptodome gnupg.py; do
    [ -e "$DIST/$m" ] && ln -sfn "$DIST/$m" "$LINKS/$m"
  done
  SITE=$(.venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
  echo "$(pwd)/$LINKS" > "$SITE/rospomdp-ros.pth"
fi
# Compile the planners' shared numba kernels now, once (numba caches them beside their sources;
# about a minute), so a first `rospomdp run` compiles only its own model. The warm-up plans a
# few steps of ARMadillo with every registered planner through the public API, with a
# throw-away model cache so the example does not land in the user's.
echo "setup: compiling the planners' numba kernels (once; about a minute the first time) ..."
SECONDS=0
WARM_CACHE=$(mktemp -d)
ROSPOMDP_CACHE="$WARM_CACHE" .venv/bin/python - <<'PY'
from rospomdp.belief import ParticleBelief
from rospomdp.gym import POMDPEnv
from rospomdp.solvers import PomcpConfig, SolverConfig, available_planners, make_planner

world = POMDPEnv("examples/armadillo", world=2)
for name in available_planners():
    belief = ParticleBelief.from_initial(world.compiled, 50, rng=0)
    config = SolverConfig(sims_per_move=300, seed=0, pomcp=PomcpConfig(root_particles=100))
    planner = make_planner(name, world.compiled, config)
    world.reset(seed=0)
    for _ in range(3):
        action, info = planner.plan(belief)
        _, _, done, _, step = world.step(action)
        belief.update(action, step["observation"])
        planner.update(action, step["obs_id"])
PY
rm -rf "$WARM_CACHE"
echo "setup: kernels ready (${SECONDS} s)"
echo "setup: done ($(.venv/bin/python --version), rospomdp $(.venv/bin/python -c 'import rospomdp; print(rospomdp.__version__)'))"
