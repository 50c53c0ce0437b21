<!-- The rospomdp dispatcher node with its settings as private parameters. Include it from a
     robot's launch file:
       <include file="$(find rospomdp)/launch/dispatcher.launch">
         <arg name="mapping" value="$(find my_robot)/mapping.yaml"/>
       </include>
     Every dispatcher flag is also a parameter of the same name (`rosrun rospomdp dispatcher
     -h`); those not listed here can be set with <param> or rosparam before the launch. -->
<launch>
  <!-- the skill-mapping file (.yaml/.yml/.json) -->
  <arg name="mapping"/>
  <!-- the TCP address the planner connects to (a non-loopback host needs a token) -->
  <arg name="host" default="127.0.0.1"/>
  <arg name="port" default="1771"/>
  <!-- shared token; empty: $ROSPOMDP_TOKEN of the node's environment, else none. A token set
       here is readable by every node of this ROS master (rosparam get) -->
  <arg name="token" default=""/>
  <!-- per-action deadlines in seconds, overriding the mapping's `timeout`, e.g.
       "{robot_navigation: 40}" -->
  <arg name="timeouts" default="{}"/>
  <!-- journal file; empty: $ROS_HOME/rospomdp/journal-PORT.jsonl -->
  <arg name="journal" default=""/>
  <arg name="node_name" default="rospomdp_dispatcher"/>
  <!-- the Python that runs the node (standard library + rospy is enough) -->
  <arg name="python" default="python3"/>

  <node pkg="rospomdp" type="dispatcher" name="$(arg node_name)" output="screen"
        required="true" launch-prefix="$(arg python)">
    <param name="mapping" type="str" value="$(arg mapping)"/>
    <param name="host" type="str" value="$(arg host)"/>
    <param name="port" type="int" value="$(arg port)"/>
    <param name="token" type="str" value="$(arg token)"/>
    <param name="journal" type="str" value="$(arg journal)"/>
    <rosparam param="timeouts" subst_value="true">$(arg timeouts)</rosparam>
  </node>
</launch>
