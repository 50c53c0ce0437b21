<?xml version="1.0" encoding="utf-8"?>
<!-- Keep ?room secured until a human guard takes over the intruder. The room is not secured
     when the module starts (initially_false): the module establishes it. A failure loses the
     rover's localization (2 in 3 failures) or times out with nothing changed. -->
<plps:maintain_plp name="guard" version="1.0" action_cost="20"
                   is_action_success_observable="true" xmlns:plps="PLP-schemas">
  <parameters>
    <execution_parameters>
      <param name="?robot"><field value="robot"/></param>
      <param name="?room"><field value="location"/></param>
    </execution_parameters>
  </parameters>
  <preconditions>
    <predicate_condition name="near"><field value="?robot"/><field value="?room"/></predicate_condition>
    <predicate_condition name="localized"><field value="?robot"/></predicate_condition>
  </preconditions>
  <maintained_condition>
    <predicate_condition name="secured"><field value="?room"/></predicate_condition>
    <initially_false/>
  </maintained_condition>
  <success_termination_condition>
    <predicate_condition name="handed_over"><field value="?room"/></predicate_condition>
  </success_termination_condition>
  <failure_termination_conditions>
    <not_condition>
      <predicate_condition name="localized"><field value="?robot"/></predicate_condition>
    </not_condition>
    <time_exception value="120"/>
  </failure_termination_conditions>
  <!-- a human guard takes over only from a room with the intruder in it -->
  <success_probability>
    <conditional_probability>
      <predicate_condition name="intruder_at"><field value="?room"/></predicate_condition>
      <probability value="0.85"/>
    </conditional_probability>
    <conditional_probability>
      <not_condition>
        <predicate_condition name="intruder_at"><field value="?room"/></predicate_condition>
      </not_condition>
      <probability value="0"/>
    </conditional_probability>
  </success_probability>
  <runtime_given_success>
    <distribution><uniform><lower_bound value="60"/><upper_bound value="120"/></uniform></distribution>
  </runtime_given_success>
  <failure_modes>
    <failure_mode>
      <not_condition>
        <predicate_condition name="localized"><field value="?robot"/></predicate_condition>
      </not_condition>
      <probability value="0.1"/>
    </failure_mode>
    <failure_mode>
      <description value="the shift timed out before a guard arrived"/>
      <probability value="0.05"/>
    </failure_mode>
  </failure_modes>
  <runtime_given_failure>
    <distribution><uniform><lower_bound value="120"/><upper_bound value="120"/></uniform></distribution>
  </runtime_given_failure>
</plps:maintain_plp>
