<?xml version="1.0" encoding="utf-8"?>
<!-- Re-localize the rover on its map (after guarding lost it). -->
<plps:achieve_plp name="localize" version="1.0" action_cost="2"
                  is_action_success_observable="true" xmlns:plps="PLP-schemas">
  <parameters>
    <execution_parameters>
      <param name="?robot"><field value="robot"/></param>
    </execution_parameters>
  </parameters>
  <side_effects>
    <predicate_effect name="localized" effecting_upon="success"><field value="?robot"/></predicate_effect>
  </side_effects>
  <achievement_goal>
    <predicate_condition name="localized"><field value="?robot"/></predicate_condition>
  </achievement_goal>
  <success_probability><probability value="0.9"/></success_probability>
  <runtime_given_success>
    <distribution><uniform><lower_bound value="2"/><upper_bound value="5"/></uniform></distribution>
  </runtime_given_success>
  <general_failure_probability><probability value="0.1"/></general_failure_probability>
  <runtime_given_failure>
    <distribution><uniform><lower_bound value="5"/><upper_bound value="5"/></uniform></distribution>
  </runtime_given_failure>
</plps:achieve_plp>
