<?xml version="1.0" encoding="utf-8"?>
<!-- Drive from ?location1 to a neighbouring ?location2 (ROS service named after the destination).
     Entering the elevator needs its door open. -->
<plps:achieve_plp name="robot_navigation" version="1.0" action_cost="120"
                  is_action_success_observable="true" xmlns:plps="PLP-schemas">
  <parameters>
    <execution_parameters>
      <param name="?robot"><field value="robot"/></param>
      <param name="?location1"><field value="discrete_location"/></param>
      <param name="?location2"><field value="discrete_location"/></param>
    </execution_parameters>
  </parameters>
  <preconditions>
    <predicate_condition name="near"><field value="?robot"/><field value="?location1"/></predicate_condition>
    <OR>
      <predicate_condition name="connected"><field value="?location1"/><field value="?location2"/></predicate_condition>
      <predicate_condition name="connected"><field value="?location2"/><field value="?location1"/></predicate_condition>
    </OR>
    <OR>
      <not_condition>
        <predicate_condition name="is_elevator"><field value="?location2"/></predicate_condition>
      </not_condition>
      <predicate_condition name="door_is_open"><field value="?location1"/></predicate_condition>
    </OR>
  </preconditions>
  <side_effects>
    <predicate_effect name="near" effecting_upon="success">
      <field value="?robot"/><field value="?location2"/>
    </predicate_effect>
    <not_effect effecting_upon="success">
      <predicate_effect name="near"><field value="?robot"/><field value="?location1"/></predicate_effect>
    </not_effect>
  </side_effects>
  <achievement_goal>
    <predicate_condition name="near"><field value="?robot"/><field value="?location2"/></predicate_condition>
  </achievement_goal>
  <success_probability><probability value="0.85"/></success_probability>
  <runtime_given_success>
    <distribution><uniform><lower_bound value="20"/><upper_bound value="40"/></uniform></distribution>
  </runtime_given_success>
  <failure_modes/>
  <runtime_given_failure>
    <distribution><uniform><lower_bound value="20"/><upper_bound value="40"/></uniform></distribution>
  </runtime_given_failure>
</plps:achieve_plp>
