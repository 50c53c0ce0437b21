"""A small PLP model written into a folder for the learning tests: a robot at ``a`` or ``b``,
an item at one of them; ``move`` (Achieve), ``look`` (Observe), ``grab`` (Achieve)."""

from __future__ import annotations

from pathlib import Path

ENV = """<?xml version="1.0" encoding="utf-8"?>
<environment_file name="environment_small" horizon="6" discount="0.95" invalid_action_penalty="-50">
  <objects_declaration>
    <typed_objects type="loc"><object name="a"/><object name="b"/></typed_objects>
    <typed_objects type="robot"><object name="r"/></typed_objects>
  </objects_declaration>
  <state_variable_types>
    <state_variable name="near" is_constant="false" type="boolean" default="false">
      <parameter_type>robot</parameter_type><parameter_type>loc</parameter_type>
    </state_variable>
    <state_variable name="item_at" is_constant="false" type="boolean" default="false">
      <parameter_type>loc</parameter_type>
    </state_variable>
    <state_variable name="holding" is_constant="false" type="boolean" default="false">
      <parameter_type>robot</parameter_type>
    </state_variable>
  </state_variable_types>
  <intermediate_variables/>
  <assign_constants_values/>
  <initial_state>
    <state_variable_with_value>
      <state_variable type="near"><param name="r"/><param name="a"/></state_variable>
      <value>true</value>
    </state_variable_with_value>
    <choice type="percents">
      <option weight="0.5">
        <state_variable_with_value>
          <state_variable type="item_at"><param name="a"/></state_variable><value>true</value>
        </state_variable_with_value>
      </option>
      <option weight="0.5">
        <state_variable_with_value>
          <state_variable type="item_at"><param name="b"/></state_variable><value>true</value>
        </state_variable_with_value>
      </option>
    </choice>
  </initial_state>
  <goal_state goal_reward="100">
    <predicate_condition name="holding"><field value="$r"/></predicate_condition>
  </goal_state>
</environment_file>
"""

MOVE = """<?xml version="1.0" encoding="utf-8"?>
<plps:achieve_plp name="move" version="1.0" action_cost="2"
                  is_action_success_observable="true" xmlns:plps="PLP-schemas">
  <parameters>
    <execution_parameters>
      <param name="?robot"><field value="robot"/></param>
      <param name="?from"><field value="loc"/></param>
      <param name="?to"><field value="loc"/></param>
    </execution_parameters>
  </parameters>
  <preconditions>
    <predicate_condition name="near"><field value="?robot"/><field value="?from"/></predicate_condition>
  </preconditions>
  <side_effects>
    <not_effect effecting_upon="success">
      <predicate_effect name="near"><field value="?robot"/><field value="?from"/></predicate_effect>
    </not_effect>
    <predicate_effect name="near" effecting_upon="success">
      <field value="?robot"/><field value="?to"/>
    </predicate_effect>
  </side_effects>
  <achievement_goal>
    <predicate_condition name="near"><field value="?robot"/><field value="?to"/></predicate_condition>
  </achievement_goal>
  <success_probability><probability value="{move}"/></success_probability>
  <runtime_given_success>
    <distribution><gamma><k-shape value="{k}"/><alpha-shape value="{theta}"/></gamma></distribution>
  </runtime_given_success>
  <failure_modes/>
  <runtime_given_failure>
    <distribution><exp><lambda-rate value="{rate}"/></exp></distribution>
  </runtime_given_failure>
</plps:achieve_plp>
"""

GRAB = """<?xml version="1.0" encoding="utf-8"?>
<plps:achieve_plp name="grab" version="1.0" action_cost="1"
                  is_action_success_observable="true" xmlns:plps="PLP-schemas">
  <parameters>
    <execution_parameters>
      <param name="?robot"><field value="robot"/></param>
      <param name="?loc"><field value="loc"/></param>
    </execution_parameters>
  </parameters>
  <preconditions>
    <predicate_condition name="near"><field value="?robot"/><field value="?loc"/></predicate_condition>
    <predicate_condition name="item_at"><field value="?loc"/></predicate_condition>
  </preconditions>
  <side_effects>
    <predicate_effect name="holding" effecting_upon="success"><field value="?robot"/></predicate_effect>
  </side_effects>
  <achievement_goal>
    <predicate_condition name="holding"><field value="?robot"/></predicate_condition>
  </achievement_goal>
  <success_probability><probability value="{grab}"/></success_probability>
  <runtime_given_success>
    <distribution><uniform><lower_bound value="1"/><upper_bound value="3"/></uniform></distribution>
  </runtime_given_success>
  <failure_modes/>
  <runtime_given_failure>
    <distribution><uniform><lower_bound value="1"/><upper_bound value="3"/></uniform></distribution>
  </runtime_given_failure>
</plps:achieve_plp>
"""

LOOK = """<?xml version="1.0" encoding="utf-8"?>
<plps:observe_plp name="look" version="1.0" action_cost="1" xmlns:plps="PLP-schemas">
  <parameters>
    <execution_parameters>
      <param name="?robot"><field value="robot"/></param>
      <param name="?loc"><field value="loc"/></param>
    </execution_parameters>
  </parameters>
  <preconditions>
    <predicate_condition name="near"><field value="?robot"/><field value="?loc"/></predicate_condition>
  </preconditions>
  <side_effects/>
  <observation_goal_parameter>
    <param name="item_at"><field value="?loc"/></param>
  </observation_goal_parameter>
  <failure_to_observe_probability><probability value="{fail}"/></failure_to_observe_probability>
  <correct_param_observation_probability>
    <probability_given_observed_value><probability value="{correct}"/></probability_given_observed_value>
  </correct_param_observation_probability>
  <runtime_given_success>
    <distribution><normal><mean value="{mean}"/><variance value="{var}"/></normal></distribution>
  </runtime_given_success>
  <runtime_given_failure>
    <distribution><uniform><lower_bound value="0"/><upper_bound value="1"/></uniform></distribution>
  </runtime_given_failure>
</plps:observe_plp>
"""

MODEL = dict(move=0.8, grab=0.7, fail=0.1, correct=0.8, k=2, theta=3, rate=0.5, mean=4, var=1)
TRUTH = dict(move=0.6, grab=0.5, fail=0.2, correct=0.7, k=4, theta=1.5, rate=0.25, mean=6, var=2)


def write_model(folder: Path, **values: float) -> Path:
    v = {**MODEL, **values}
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "environment_small.xml").write_text(ENV)
    (folder / "move.xml").write_text(MOVE.format(**v))
    (folder / "grab.xml").write_text(GRAB.format(**v))
    (folder / "look.xml").write_text(LOOK.format(**v))
    return folder
