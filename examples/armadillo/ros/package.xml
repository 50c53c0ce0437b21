<?xml version="1.0"?>
<!-- The ARMadillo example as a ROS 1 package: the simulated robot node, its skill mappings and
     service/action types (generated at run time), and launch/armadillo.launch, which starts the
     robot and the rospomdp dispatcher. Nothing to build; see README.md. -->
<package format="2">
  <name>rospomdp_armadillo</name>
  <version>0.1.0</version>
  <description>
    A simulated ARMadillo robot serving the ARMadillo PLP model's skills as ROS services and an
    actionlib server, and the launch file that runs it with the rospomdp dispatcher.
  </description>
  <maintainer email="rospomdp@example.org">rospomdp maintainers</maintainer>
  <license>MIT</license>
  <exec_depend>rospomdp</exec_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>actionlib</exec_depend>
</package>
