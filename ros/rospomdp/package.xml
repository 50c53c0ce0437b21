<?xml version="1.0"?>
<!-- The rospomdp dispatcher as a ROS 1 package: nothing to build (pure Python, message and
     service types generated at run time), so no CMakeLists.txt; rospack/roslaunch find it on
     ROS_PACKAGE_PATH. The version is pyproject.toml's (tests/ros/test_launch.py checks). -->
<package format="2">
  <name>rospomdp</name>
  <version>0.1.0</version>
  <description>
    The rospomdp dispatcher node: executes the actions an online POMDP planner chooses as ROS
    service calls and actionlib goals, from a skill-mapping file, and answers with symbolic
    observations. Settings come from its private parameters (launch/dispatcher.launch).
  </description>
  <maintainer email="rospomdp@example.org">rospomdp maintainers</maintainer>
  <license>MIT</license>
  <exec_depend>rospy</exec_depend>
  <exec_depend>actionlib</exec_depend>
  <exec_depend>actionlib_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>genpy</exec_depend>
  <exec_depend>roslaunch</exec_depend>
</package>
