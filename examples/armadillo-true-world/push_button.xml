<?xml version="1.0" encoding="utf-8"?>
<!-- Press the elevator call ?button at ?near_elevator: opens the door there (and only there).
     Not needed for the goal; only push_button(armadillo, near_elevator1, up) is ever legal. -->
<plps:achieve_plp name="push_button" version="1.0" action_cost="160"
                  is_action_success_observable="true" xmlns:plps="PLP-schemas">
  <parameters>
    <execution_parameters>
      <param name="?robot"><field value="robot"/></param>
      <param name="?near_elevator"><field value="discrete_location"/></param>
      <param name="?button"><field value="outer_elv_button"/></param>
    </execution_parameters>
  </parameters>
  <preconditions>
    <predicate_condition name="buttton_associated"><field value="?button"/><field value="?near_elevator"/></predicate_condition>
    <predicate_condition name="near"><field value="?robot"/><field value="?near_elevator"/></predicate_condition>
    <predicate_condition name="hand_empty"><field value="?robot"/></predicate_condition>
  </preconditions>
  <side_effects>
    <predicate_effect name="door_is_open" effecting_upon="success">
      <field value="?near_elevator"/>
    </predicate_effect>
  </side_effects>
  <achievement_goal>
    <predicate_condition name="door_is_open"><field value="?near_elevator"/></predicate_condition>
  </achievement_goal>
  <success_probability><probability value="0.93"/></success_probability>
  <runtime_given_success>
    <distribution><uniform><lower_bound value="8"/><upper_bound value="8"/></uniform></distribution>
  </runtime_given_success>
  <failure_modes/>
  <runtime_given_failure>
    <distribution><uniform><lower_bound value="8"/><upper_bound value="8"/></uniform></distribution>
  </runtime_given_failure>
</plps:achieve_plp>
