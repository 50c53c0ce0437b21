<?xml version="1.0" encoding="utf-8"?>
<!-- A person detector on the rover's camera: reports "detected" with p = 0.9 when the intruder
     is in the room (true positive) and with p = 0.1 when it is not (false positive). -->
<plps:detect_plp name="detect_intruder" version="1.0" action_cost="1" xmlns:plps="PLP-schemas">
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
  <detection_goal>
    <predicate_condition name="intruder_at"><field value="?room"/></predicate_condition>
  </detection_goal>
  <success_prob_given_condition>
    <conditional_probability>
      <predicate_condition name="intruder_at"><field value="?room"/></predicate_condition>
      <probability value="0.9"/>
    </conditional_probability>
    <conditional_probability>
      <not_condition>
        <predicate_condition name="intruder_at"><field value="?room"/></predicate_condition>
      </not_condition>
      <probability value="0.1"/>
    </conditional_probability>
  </success_prob_given_condition>
</plps:detect_plp>
