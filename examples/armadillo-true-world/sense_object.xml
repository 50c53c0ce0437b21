<?xml version="1.0" encoding="utf-8"?>
<!-- Look for ?obj at ?location. Fails to report (observation "failure") with p = 0.01;
     otherwise reports whether object_at(?obj, ?location) holds, correct with p = 0.65 (the model says 0.8). -->
<plps:observe_plp name="sense_object" version="1.0" action_cost="120" xmlns:plps="PLP-schemas">
  <parameters>
    <execution_parameters>
      <param name="?robot"><field value="robot"/></param>
      <param name="?obj"><field value="obj"/></param>
      <param name="?location"><field value="discrete_location"/></param>
    </execution_parameters>
    <input_parameters>
      <param name="rgb_image" read_frequency="5"/>
    </input_parameters>
  </parameters>
  <required_resources>
    <resource name="robot_camera"><status type="exclusive"/></resource>
  </required_resources>
  <preconditions>
    <predicate_condition name="near"><field value="?robot"/><field value="?location"/></predicate_condition>
    <predicate_condition name="possible_location"><field value="?obj"/><field value="?location"/></predicate_condition>
    <predicate_condition name="pickable"><field value="?obj"/></predicate_condition>
  </preconditions>
  <side_effects/>
  <observation_goal_parameter>
    <param name="object_at"><field value="?obj"/><field value="?location"/></param>
  </observation_goal_parameter>
  <failure_to_observe_probability><probability value="0.01"/></failure_to_observe_probability>
  <correct_param_observation_probability>
    <probability_given_observed_value><probability value="0.65"/></probability_given_observed_value>
  </correct_param_observation_probability>
  <runtime_given_success>
    <distribution><normal><mean value="10"/><variance value="4"/></normal></distribution>
  </runtime_given_success>
  <runtime_given_failure>
    <distribution><uniform><lower_bound value="0"/><upper_bound value="20"/></uniform></distribution>
  </runtime_given_failure>
</plps:observe_plp>
