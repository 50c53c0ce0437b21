<?xml version="1.0" encoding="utf-8"?>
<!-- Drive from ?from to a connected ?to; needs the rover localized. -->
<plps:achieve_plp name="navigate" version="1.0" action_cost="1"
                  is_action_success_observable="true" xmlns:plps="PLP-schemas">
  <parameters>
    <execution_parameters>
      <param name="?robot"><field value="robot"/></param>
      <param name="?from"><field value="location"/></param>
      <param name="?to"><field value="location"/></param>
    </execution_parameters>
  </parameters>
  <preconditions>
    <predicate_condition name="near"><field value="?robot"/><field value="?from"/></predicate_condition>
    <predicate_condition name="localized"><field value="?robot"/></predicate_condition>
    <OR>
      <predicate_condition name="connected"><field value="?from"/><field value="?to"/></predicate_condition>
      <predicate_condition name="connected"><field value="?to"/><field value="?from"/></predicate_condition>
    </OR>
  </preconditions>
  <side_effects>
    <predicate_effect name="near" effecting_upon="success">
      <field value="?robot"/><field value="?to"/>
    </predicate_effect>
    <not_effect effecting_upon="success">
      <predicate_effect name="near"><field value="?robot"/><field value="?from"/></predicate_effect>
    </not_effect>
  </side_effects>
  <!-- the rover gets closer to ?to: checked twice a second (the ROS mapping names the topic) -->
  <progress_measures>
    <progress_measure frequency="2">
      <formula_condition key_description="closer_to_target">
        <expression value="distance_to_target"/>
        <operator type="less"/>
        <expression value="distance_to_target@pre"/>
      </formula_condition>
    </progress_measure>
  </progress_measures>
  <achievement_goal>
    <predicate_condition name="near"><field value="?robot"/><field value="?to"/></predicate_condition>
  </achievement_goal>
  <success_probability><probability value="0.95"/></success_probability>
  <runtime_given_success>
    <distribution><uniform><lower_bound value="10"/><upper_bound value="20"/></uniform></distribution>
  </runtime_given_success>
  <failure_modes/>
  <runtime_given_failure>
    <distribution><uniform><lower_bound value="10"/><upper_bound value="20"/></uniform></distribution>
  </runtime_given_failure>
</plps:achieve_plp>
