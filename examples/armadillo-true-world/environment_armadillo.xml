<?xml version="1.0" encoding="utf-8"?>
<!--
  The ARMadillo can-fetching task (ROS-POMDP, PlanRob 2020): the robot starts near the
  elevator, a can is on the corridor table (p = 0.6) or on the table outside lab 211 (p = 0.4);
  bring it to the auditorium table and return near the elevator. See README.md for the map.
  invalid_action_penalty is our extension (the reward of an invalid action; the paper's -3400).
-->
<environment_file name="environment_armadillo" horizon="15" discount="0.99"
                  invalid_action_penalty="-3400" version="1.0">
  <objects_declaration>
    <typed_objects type="discrete_location">
      <object name="lab211"/>
      <object name="outside_lab211"/>
      <object name="auditorium"/>
      <object name="corridor"/>
      <object name="near_elevator1"/>
      <object name="elevator1"/>
      <object name="open_area"/>
      <object name="corner_area"/>
    </typed_objects>
    <typed_objects type="outer_elv_button">
      <object name="up"/>
      <object name="down"/>
    </typed_objects>
    <typed_objects type="robot">
      <object name="armadillo"/>
    </typed_objects>
    <!-- tables are objects too: placing the can "on ?obj2" means where ?obj2 is -->
    <typed_objects type="obj">
      <object name="can"/>
      <object name="table1"/>
      <object name="table2"/>
      <object name="table3"/>
      <object name="table4"/>
    </typed_objects>
  </objects_declaration>

  <state_variable_types>
    <state_variable name="object_at" is_constant="false" type="boolean" default="false">
      <parameter_type>obj</parameter_type>
      <parameter_type>discrete_location</parameter_type>
    </state_variable>
    <state_variable name="connected" is_constant="true" type="boolean" default="false">
      <parameter_type>discrete_location</parameter_type>
      <parameter_type>discrete_location</parameter_type>
    </state_variable>
    <state_variable name="possible_location" is_constant="false" type="boolean" default="false">
      <parameter_type>obj</parameter_type>
      <parameter_type>discrete_location</parameter_type>
    </state_variable>
    <state_variable name="near" is_constant="false" type="boolean" default="false">
      <parameter_type>robot</parameter_type>
      <parameter_type>discrete_location</parameter_type>
    </state_variable>
    <state_variable name="hand_empty" is_constant="false" type="boolean" default="true">
      <parameter_type>robot</parameter_type>
    </state_variable>
    <state_variable name="door_is_open" is_constant="false" type="boolean" default="false">
      <parameter_type>discrete_location</parameter_type>
    </state_variable>
    <!-- spelled with three t as in the paper's files, so that both give the same model -->
    <state_variable name="buttton_associated" is_constant="true" type="boolean" default="false">
      <parameter_type>outer_elv_button</parameter_type>
      <parameter_type>discrete_location</parameter_type>
    </state_variable>
    <state_variable name="is_elevator" is_constant="true" type="boolean" default="false">
      <parameter_type>discrete_location</parameter_type>
    </state_variable>
    <state_variable name="pickable" is_constant="false" type="boolean" default="false">
      <parameter_type>obj</parameter_type>
    </state_variable>
    <state_variable name="holding" is_constant="false" type="boolean" default="false">
      <parameter_type>robot</parameter_type>
      <parameter_type>obj</parameter_type>
    </state_variable>
  </state_variable_types>

  <intermediate_variables/>

  <assign_constants_values>
    <state_variable_with_value>
      <state_variable type="buttton_associated"><param name="up"/><param name="near_elevator1"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="is_elevator"><param name="elevator1"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <!-- the map: each edge once; robot_navigation accepts either direction -->
    <state_variable_with_value>
      <state_variable type="connected"><param name="open_area"/><param name="near_elevator1"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="connected"><param name="open_area"/><param name="auditorium"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="connected"><param name="open_area"/><param name="corridor"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="connected"><param name="open_area"/><param name="corner_area"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="connected"><param name="corner_area"/><param name="outside_lab211"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="connected"><param name="lab211"/><param name="outside_lab211"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="connected"><param name="corner_area"/><param name="auditorium"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="connected"><param name="corner_area"/><param name="corridor"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="connected"><param name="corner_area"/><param name="near_elevator1"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="connected"><param name="near_elevator1"/><param name="corridor"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="connected"><param name="near_elevator1"/><param name="auditorium"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="connected"><param name="corridor"/><param name="auditorium"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="connected"><param name="near_elevator1"/><param name="elevator1"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
  </assign_constants_values>

  <initial_state>
    <state_variable_with_value>
      <state_variable type="possible_location"><param name="can"/><param name="corridor"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="possible_location"><param name="can"/><param name="outside_lab211"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="hand_empty"><param name="armadillo"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="pickable"><param name="can"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="near"><param name="armadillo"/><param name="near_elevator1"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="object_at"><param name="table1"/><param name="corridor"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="object_at"><param name="table2"/><param name="lab211"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="object_at"><param name="table3"/><param name="auditorium"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="object_at"><param name="table4"/><param name="outside_lab211"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <!-- where the can is: world 1 (corridor) or world 2 (outside lab 211) -->
    <choice type="percents">
      <option weight="0.6">
        <state_variable_with_value>
          <state_variable type="object_at"><param name="can"/><param name="corridor"/></state_variable>
          <value>true</value>
        </state_variable_with_value>
      </option>
      <option weight="0.4">
        <state_variable_with_value>
          <state_variable type="object_at"><param name="can"/><param name="outside_lab211"/></state_variable>
          <value>true</value>
        </state_variable_with_value>
      </option>
    </choice>
  </initial_state>

  <!-- paid once when reached; the episode then ends -->
  <goal_state goal_reward="1400">
    <AND>
      <predicate_condition name="object_at"><field value="$can"/><field value="$auditorium"/></predicate_condition>
      <predicate_condition name="near"><field value="$armadillo"/><field value="$near_elevator1"/></predicate_condition>
    </AND>
  </goal_state>
</environment_file>
