"""Which elements and attributes each PLP-dialect element may have (2016 XSDs + ROS-POMDP).

A table, keyed by element name, of the attributes and child elements it accepts; ``validate``
walks a whole document with it so that a typo anywhere (also in documentation-only parts such
as runtimes or resources) is reported with file:line and a "did you mean".
"""

from __future__ import annotations

from rospomdp.errors import ModelError, did_you_mean
from rospomdp.io.plp.xmlsafe import XNode

CONDITIONS = frozenset(
    {
        "predicate_condition",
        "formula_condition",
        "not_condition",
        "AND",
        "OR",
        "forall_condition",
        "exists_condition",
        "bernoulli_sample_condition",
    }
)
EFFECTS = frozenset(
    {"predicate_effect", "not_effect", "assignment_effect", "forall_effect", "conditional_effect"}
)
PROBS = frozenset({"probability", "conditional_probability"})
RUNTIMES = frozenset({"distribution", "conditional_distribution"})
UPON = frozenset({"effecting_upon"})
ROOT_ATTRS = frozenset(
    {
        "name",
        "version",
        "glue_file_location",
        "action_cost",
        "is_action_success_observable",
        "xsi:schemaLocation",
        "xsi:noNamespaceSchemaLocation",
    }
)
COMMON = frozenset(
    {
        "parameters",
        "variables",
        "constants",
        "required_resources",
        "preconditions",
        "concurrency_conditions",
        "concurrent_modules",
        "side_effects",
        "progress_measures",
    }
)
PLP_ROOTS = ("achieve_plp", "observe_plp", "maintain_plp", "detect_plp")

E = frozenset
#: element -> (allowed attributes, allowed child elements)
SCHEMA: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    # ---- roots
    "achieve_plp": (
        ROOT_ATTRS,
        COMMON
        | {
            "achievement_goal",
            "success_termination_condition",
            "success_probability",
            "runtime_given_success",
            "failure_modes",
            "general_failure_probability",
            "failure_termination_condition",
            "runtime_given_failure",
        },
    ),
    "observe_plp": (
        ROOT_ATTRS,
        COMMON
        | {
            "observation_goal_condition",
            "observation_goal_parameter",
            "failure_to_observe_probability",
            "failure_termination_condition",
            "correct_condition_observation_probability",
            "correct_param_observation_probability",
            "runtime_given_success",
            "runtime_given_failure",
        },
    ),
    "maintain_plp": (
        ROOT_ATTRS,
        COMMON
        | {
            "maintained_condition",
            "success_termination_condition",
            "failure_termination_conditions",
            "success_probability",
            "runtime_given_success",
            "failure_modes",
            "general_failure_probability",
            "runtime_given_failure",
        },
    ),
    "detect_plp": (ROOT_ATTRS, COMMON | {"detection_goal", "success_prob_given_condition"}),
    # ---- common part
    "parameters": (
        E(),
        E({"execution_parameters", "input_parameters", "output_parameters", "non_observable"}),
    ),
    "execution_parameters": (E(), E({"param"})),
    "input_parameters": (E(), E({"param"})),
    "output_parameters": (E(), E({"param"})),
    "non_observable": (E(), E({"param"})),
    "param": (E({"name", "read_frequency", "error_param"}), E({"field"})),
    "field": (E({"value"}), E()),
    "variables": (E(), E({"var"})),
    "var": (E({"name", "type", "input"}), E({"possible_range", "possible_value"})),
    "possible_range": (E({"min_value", "min_inclusive", "max_value", "max_inclusive"}), E()),
    "possible_value": (E({"value"}), E()),
    "constants": (E(), E({"constant"})),
    "constant": (E({"name", "type", "value", "is_plan"}), E()),
    "required_resources": (E(), E({"resource"})),
    "resource": (E({"name", "quantity"}), E({"status"})),
    "status": (E({"type", "frequency", "duration"}), E()),
    "preconditions": (E(), CONDITIONS),
    "concurrency_conditions": (E(), CONDITIONS),
    "concurrent_modules": (E(), E({"module", "complete_mutex"})),
    "module": (E({"name", "concurrency_type"}), E()),
    "complete_mutex": (E(), E()),
    "side_effects": (E(), EFFECTS),
    "progress_measures": (E(), E({"progress_measure"})),
    "progress_measure": (E({"frequency"}), CONDITIONS),
    # ---- conditions
    "predicate_condition": (E({"name"}), E({"field"})),
    "formula_condition": (E({"key_description"}), E({"expression", "operator", "inside_range"})),
    "expression": (E({"value"}), E()),
    "operator": (E({"type"}), E()),
    "inside_range": (E(), E({"range"})),
    "range": (E({"min_value", "min_inclusive", "max_value", "max_inclusive"}), E()),
    "not_condition": (E(), CONDITIONS),
    "AND": (E(), CONDITIONS),
    "OR": (E(), CONDITIONS),
    "forall_condition": (E(), CONDITIONS | {"param"}),
    "exists_condition": (E(), CONDITIONS | {"param"}),
    "bernoulli_sample_condition": (E(), E({"probability"})),
    # ---- effects
    "predicate_effect": (E({"name"}) | UPON, E({"field"})),
    "not_effect": (UPON, E({"predicate_effect"})),
    "assignment_effect": (E({"key_description"}) | UPON, E({"param", "expression"})),
    "forall_effect": (UPON, EFFECTS | {"param"}),
    "conditional_effect": (UPON, CONDITIONS | EFFECTS),
    # ---- probabilities and runtimes
    "probability": (E({"value"}), E()),
    "conditional_probability": (E(), CONDITIONS | {"probability"}),
    "success_probability": (E(), PROBS),
    "general_failure_probability": (E(), PROBS),
    "failure_to_observe_probability": (E(), PROBS),
    "correct_condition_observation_probability": (E(), PROBS),
    "probability_given_observed_value": (E(), PROBS),
    "success_prob_given_condition": (E(), PROBS),
    "correct_param_observation_probability": (
        E(),
        E({"probability_given_observed_value", "confidence_interval", "confidence_level"}),
    ),
    "confidence_interval": (E(), E({"lower_bound", "upper_bound"})),
    "confidence_level": (E({"value"}), E()),
    "failure_modes": (E(), E({"failure_mode"})),
    "failure_mode": (E(), CONDITIONS | PROBS | {"description"}),
    "description": (E({"value"}), E()),
    "runtime_given_success": (E(), RUNTIMES),
    "runtime_given_failure": (E(), RUNTIMES),
    "time_until_true": (E(), RUNTIMES),
    "conditional_distribution": (E(), CONDITIONS | {"distribution"}),
    "distribution": (E(), E({"uniform", "normal", "gamma", "exp", "other_dist"})),
    "uniform": (E(), E({"lower_bound", "upper_bound"})),
    "lower_bound": (E({"value", "inclusive"}), E()),
    "upper_bound": (E({"value", "inclusive"}), E()),
    "normal": (E(), E({"mean", "variance"})),
    "mean": (E({"value"}), E()),
    "variance": (E({"value"}), E()),
    "gamma": (E(), E({"k-shape", "alpha-shape", "\u0398-scale"})),
    "k-shape": (E({"value"}), E()),
    "alpha-shape": (E({"value"}), E()),
    "\u0398-scale": (E({"value"}), E()),
    "exp": (E(), E({"lambda-rate", "\u03bb-rate"})),
    "lambda-rate": (E({"value"}), E()),
    "\u03bb-rate": (E({"value"}), E()),
    "other_dist": (E({"description"}), E()),
    # ---- type-specific blocks
    "achievement_goal": (E(), CONDITIONS),
    "success_termination_condition": (E(), CONDITIONS | {"time_exception"}),
    "failure_termination_condition": (E(), CONDITIONS),
    "failure_termination_conditions": (E(), CONDITIONS | {"time_exception"}),
    "time_exception": (E({"value"}), E()),
    "observation_goal_condition": (E({"result_parameter_name"}), CONDITIONS),
    "observation_goal_parameter": (E(), E({"param"})),
    "maintained_condition": (E(), CONDITIONS | {"initially_true", "initially_false"}),
    "initially_true": (E(), E()),
    "initially_false": (E(), E({"time_until_true"})),
    "detection_goal": (E({"result_parameter_name"}), CONDITIONS),
    # ---- glue files
    "code_generator_glue": (E({"xsi:schemaLocation"}), E({"import", "parameter_location"})),
    "import": (E({"from"}), E({"python_class"})),
    "python_class": (E(), E()),
    "parameter_location": (E(), E({"param", "ROS_topic"})),
    "ROS_topic": (E({"name", "message_type"}), E({"field_in_message"})),
    "field_in_message": (E({"field_name", "field_type"}), E()),
    # ---- the Environment file
    "environment_file": (
        E(
            {
                "name",
                "max_concurrent_actions",
                "horizon",
                "discount",
                "version",
                "invalid_action_penalty",
            }
        ),
        E(
            {
                "objects_declaration",
                "state_variable_types",
                "intermediate_variables",
                "assign_constants_values",
                "initial_state",
                "goal_state",
                "temporal",
            }
        ),
    ),
    "objects_declaration": (E(), E({"typed_objects"})),
    "typed_objects": (E({"type"}), E({"object"})),
    "object": (E({"name"}), E()),
    "state_variable_types": (E(), E({"state_variable"})),
    # state_variable: a declaration (name, is_constant, ...) or a reference (type)
    "state_variable": (
        E({"name", "is_constant", "type", "default"}),
        E({"parameter_type", "param"}),
    ),
    "parameter_type": (E(), E()),
    "intermediate_variables": (E(), E({"intermediate_variable"})),
    "intermediate_variable": (
        E({"name", "type", "default", "intermediate_level"}),
        E({"parameter_type"}),
    ),
    "assign_constants_values": (E(), E({"state_variable_with_value"})),
    "state_variable_with_value": (
        E({"probability_type", "probability_parameters"}),
        E({"state_variable", "value"}),
    ),
    "value": (E(), E()),
    "initial_state": (E(), E({"state_variable_with_value", "choice"})),
    "choice": (E({"type"}), E({"option"})),
    "option": (E({"weight"}), E({"state_variable_with_value"})),
    "goal_state": (E({"goal_reward"}), CONDITIONS),
    "temporal": (
        E({"termination_time"}),
        E({"time_reward_function", "temporal_environment_changes"}),
    ),
    "time_reward_function": (E(), E({"reward_by_goal_reached_time"})),
    "reward_by_goal_reached_time": (
        E({"time_range_start", "time_range_end", "one_time_reward", "reward_per_time_unit"}),
        E(),
    ),
    "temporal_environment_changes": (E(), E({"temporal_environment_change"})),
    "temporal_environment_change": (
        E({"change_time", "reaccuring_every"}),
        E({"conditional_effect"}),
    ),
}

#: Elements whose text content is their value.
TEXT_ELEMENTS = frozenset({"value", "parameter_type", "python_class"})


def validate(node: XNode) -> None:
    """Raise ModelError at the first unknown child element or attribute below ``node``."""
    allowed = SCHEMA.get(node.tag)
    if allowed is None:  # only possible for the root: children are checked by their parent
        raise ModelError(
            f"unknown element <{node.tag}>", node.src(), did_you_mean(node.tag, SCHEMA)
        )
    attrs, children = allowed
    for a in node.attrs:
        if a not in attrs:
            hint = did_you_mean(a, attrs)
            expected = ", ".join(sorted(attrs)) if attrs else "none"
            raise ModelError(
                f"unknown attribute '{a}' on <{node.tag}> (allowed: {expected})",
                node.src(f"<{node.tag}>"),
                hint,
            )
    for c in node.children:
        if c.tag not in children:
            hint = did_you_mean(c.tag, children)
            expected = ", ".join(sorted(children)) if children else "no child elements"
            raise ModelError(
                f"unknown element <{c.tag}> inside <{node.tag}> (expected: {expected})",
                c.src(f"<{c.tag}>"),
                hint,
            )
        validate(c)
