<!-- The ARMadillo example on ROS: the simulated robot and the rospomdp dispatcher, each with
     its settings as private parameters:
       roslaunch rospomdp_armadillo armadillo.launch world:=1
     then plan through the dispatcher at tcp://127.0.0.1:1771 (README.md, "Run it with
     roslaunch"). -->
<launch>
  <!-- the true world: 1 = the can in the corridor, 2 = outside lab 211, 0 = sampled -->
  <arg name="world" default="0"/>
  <arg name="seed" default="0"/>
  <!-- mapping.yaml (every skill a service) or mapping_action.yaml (navigation an action) -->
  <arg name="mapping" default="$(find rospomdp_armadillo)/mapping.yaml"/>
  <!-- action skills take their PLP runtime times this -->
  <arg name="time_scale" default="1.0"/>
  <!-- append each true step to this JSON-lines file (empty: none) -->
  <arg name="trace" default=""/>
  <!-- the dispatcher's address, token and per-action deadlines (dispatcher.launch) -->
  <arg name="host" default="127.0.0.1"/>
  <arg name="port" default="1771"/>
  <arg name="token" default=""/>
  <arg name="timeouts" default="{}"/>
  <arg name="journal" default=""/>
  <!-- the robot's Python needs rospomdp and numpy; the dispatcher's only rospy -->
  <arg name="python" default="python3"/>
  <arg name="dispatcher_python" default="python3"/>

  <node pkg="rospomdp_armadillo" type="robot_node.py" name="armadillo_sim" output="screen"
        required="true" launch-prefix="$(arg python)" args="--rosparam">
    <param name="model" type="str" value="$(find rospomdp_armadillo)/.."/>
    <param name="mapping" type="str" value="$(arg mapping)"/>
    <param name="world" type="int" value="$(arg world)"/>
    <param name="seed" type="int" value="$(arg seed)"/>
    <param name="time_scale" type="double" value="$(arg time_scale)"/>
    <param name="trace" type="str" value="$(arg trace)"/>
  </node>

  <!-- record the planner's topics (rospomdp run/demo with the ros-topics flag) into this bag
       while the launch runs; empty: no recording -->
  <arg name="bag" default=""/>
  <node if="$(eval arg('bag') != '')" pkg="rosbag" type="record" name="rospomdp_record"
        args="-O $(arg bag) /rospomdp/belief /rospomdp/action /rospomdp/observation /rospomdp/events"/>

  <include file="$(find rospomdp)/launch/dispatcher.launch">
    <arg name="mapping" value="$(arg mapping)"/>
    <arg name="host" value="$(arg host)"/>
    <arg name="port" value="$(arg port)"/>
    <arg name="token" value="$(arg token)"/>
    <arg name="timeouts" value="$(arg timeouts)"/>
    <arg name="journal" value="$(arg journal)"/>
    <arg name="python" value="$(arg dispatcher_python)"/>
  </include>
</launch>
