<?xml version="1.0" encoding="utf-8"?>
<!-- Pick ?obj up at ?location with an empty hand. -->
<plps:achieve_plp name="pick_unknown" version="1.0" action_cost="100"
                  is_action_success_observable="true" xmlns:plps="PLP-schemas">
  <parameters>
    <execution_parameters>
      <param name="?robot"><field value="robot"/></param>
      <param name="?obj"><field value="obj"/></param>
      <param name="?location"><field value="discrete_location"/></param>
    </execution_parameters>
  </parameters>
  <required_resources>
    <resource name="robot_arm"><status type="exclusive"/></resource>
  </required_resources>
  <preconditions>
    <predicate_condition name="hand_empty"><field value="?robot"/></predicate_condition>
    <predicate_condition name="object_at"><field value="?obj"/><field value="?location"/></predicate_condition>
    <predicate_condition name="near"><field value="?robot"/><field value="?location"/></predicate_condition>
    <predicate_condition name="pickable"><field value="?obj"/></predicate_condition>
  </preconditions>
  <side_effects>
    <not_effect effecting_upon="success">
      <predicate_effect name="object_at"><field value="?obj"/><field value="?location"/></predicate_effect>
    </not_effect>
    <not_effect effecting_upon="success">
      <predicate_effect name="hand_empty"><field value="?robot"/></predicate_effect>
    </not_effect>
    <predicate_effect name="holding" effecting_upon="success">
      <field value="?robot"/><field value="?obj"/>
    </predicate_effect>
  </side_effects>
  <achievement_goal>
    <predicate_condition name="holding"><field value="?robot"/><field value="?obj"/></predicate_condition>
  </achievement_goal>
  <success_probability><probability value="0.75"/></success_probability>
  <runtime_given_success>
    <distribution><uniform><lower_bound value="5"/><upper_bound value="9"/></uniform></distribution>
  </runtime_given_success>
  <failure_modes/>
  <runtime_given_failure>
    <distribution><uniform><lower_bound value="5"/><upper_bound value="9"/></uniform></distribution>
  </runtime_given_failure>
</plps:achieve_plp>
