<?xml version="1.0" encoding="utf-8"?>
<!--
  Patrol: an intruder hides in the hall or in the lab (p = 0.5 each). The rover starts at the
  dock, finds the intruder with a noisy detector (Detect PLP) and guards that room until a
  human guard takes over (Maintain PLP). See README.md.
  invalid_action_penalty is our extension (the reward of an invalid action).
-->
<environment_file name="environment_patrol" horizon="15" discount="0.95"
                  invalid_action_penalty="-50" version="1.0">
  <objects_declaration>
    <typed_objects type="robot"><object name="rover"/></typed_objects>
    <typed_objects type="location">
      <object name="dock"/>
      <object name="hall"/>
      <object name="lab"/>
    </typed_objects>
  </objects_declaration>

  <state_variable_types>
    <state_variable name="near" is_constant="false" type="boolean" default="false">
      <parameter_type>robot</parameter_type>
      <parameter_type>location</parameter_type>
    </state_variable>
    <state_variable name="connected" is_constant="true" type="boolean" default="false">
      <parameter_type>location</parameter_type>
      <parameter_type>location</parameter_type>
    </state_variable>
    <state_variable name="localized" is_constant="false" type="boolean" default="false">
      <parameter_type>robot</parameter_type>
    </state_variable>
    <state_variable name="intruder_at" is_constant="false" type="boolean" default="false">
      <parameter_type>location</parameter_type>
    </state_variable>
    <state_variable name="secured" is_constant="false" type="boolean" default="false">
      <parameter_type>location</parameter_type>
    </state_variable>
    <state_variable name="handed_over" is_constant="false" type="boolean" default="false">
      <parameter_type>location</parameter_type>
    </state_variable>
  </state_variable_types>

  <intermediate_variables/>

  <assign_constants_values>
    <!-- every pair of rooms is connected; navigate accepts either direction -->
    <state_variable_with_value>
      <state_variable type="connected"><param name="dock"/><param name="hall"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="connected"><param name="dock"/><param name="lab"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="connected"><param name="hall"/><param name="lab"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
  </assign_constants_values>

  <initial_state>
    <state_variable_with_value>
      <state_variable type="near"><param name="rover"/><param name="dock"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <state_variable_with_value>
      <state_variable type="localized"><param name="rover"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <!-- where the intruder hides -->
    <choice type="percents">
      <option weight="0.5">
        <state_variable_with_value>
          <state_variable type="intruder_at"><param name="hall"/></state_variable>
          <value>true</value>
        </state_variable_with_value>
      </option>
      <option weight="0.5">
        <state_variable_with_value>
          <state_variable type="intruder_at"><param name="lab"/></state_variable>
          <value>true</value>
        </state_variable_with_value>
      </option>
    </choice>
  </initial_state>

  <!-- paid once when reached; the episode then ends -->
  <goal_state goal_reward="100">
    <AND>
      <predicate_condition name="intruder_at"><field value="?room"/></predicate_condition>
      <predicate_condition name="secured"><field value="?room"/></predicate_condition>
      <predicate_condition name="handed_over"><field value="?room"/></predicate_condition>
    </AND>
  </goal_state>
</environment_file>
