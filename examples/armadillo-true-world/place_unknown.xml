<?xml version="1.0" encoding="utf-8"?>
<!-- Put the held ?obj1 on ?obj2 (a table) at ?location. -->
<plps:achieve_plp name="place_unknown" version="1.0" action_cost="100"
                  is_action_success_observable="true" xmlns:plps="PLP-schemas">
  <parameters>
    <execution_parameters>
      <param name="?robot"><field value="robot"/></param>
      <param name="?obj1"><field value="obj"/></param>
      <param name="?obj2"><field value="obj"/></param>
      <param name="?location"><field value="discrete_location"/></param>
    </execution_parameters>
  </parameters>
  <required_resources>
    <resource name="robot_arm"><status type="exclusive"/></resource>
  </required_resources>
  <preconditions>
    <predicate_condition name="holding"><field value="?robot"/><field value="?obj1"/></predicate_condition>
    <predicate_condition name="object_at"><field value="?obj2"/><field value="?location"/></predicate_condition>
    <predicate_condition name="near"><field value="?robot"/><field value="?location"/></predicate_condition>
  </preconditions>
  <side_effects>
    <not_effect effecting_upon="success">
      <predicate_effect name="holding"><field value="?robot"/><field value="?obj1"/></predicate_effect>
    </not_effect>
    <predicate_effect name="object_at" effecting_upon="success">
      <field value="?obj1"/><field value="?location"/>
    </predicate_effect>
    <predicate_effect name="hand_empty" effecting_upon="success">
      <field value="?robot"/>
    </predicate_effect>
  </side_effects>
  <achievement_goal>
    <predicate_condition name="object_at"><field value="?obj1"/><field value="?location"/></predicate_condition>
  </achievement_goal>
  <success_probability><probability value="0.93"/></success_probability>
  <runtime_given_success>
    <distribution><uniform><lower_bound value="8"/><upper_bound value="14"/></uniform></distribution>
  </runtime_given_success>
  <failure_modes/>
  <runtime_given_failure>
    <distribution><uniform><lower_bound value="8"/><upper_bound value="14"/></uniform></distribution>
  </runtime_given_failure>
</plps:achieve_plp>
