"""Every error class of the PLP reader names the file, the line and what was expected."""

from __future__ import annotations

import re
import time

import pytest

from rospomdp.errors import ModelError
from rospomdp.io.plp import read_plp_file, read_plp_folder, read_plp_folder_full
from rospomdp.io.plp.xmlsafe import MAX_XML_BYTES
from tests.io.plp.conftest import Folder


def err(folder: Folder, name: str | None = None, line: int | None = None) -> ModelError:
    """Read the folder; return the ModelError, checking its file and line."""
    with pytest.raises(ModelError) as info:
        read_plp_folder(folder.path)
    e = info.value
    if name is not None:
        assert e.src is not None and e.src.file.endswith(name), str(e)
        if line is not None:
            assert e.src.line == line, str(e)
            assert f"{name}:{line}:" in str(e)
    return e


# ----------------------------------------------------------------------------- XML level
def test_malformed_xml(ours: Folder):
    line = ours.edit("pick_unknown.xml", "</preconditions>", "</precondition>")
    e = err(ours, "pick_unknown.xml", line)
    assert "malformed XML: mismatched tag" in str(e)


def test_billion_laughs_refused_fast(ours: Folder):
    lol = "".join(f'<!ENTITY lol{i} "{("&lol" + str(i - 1) + ";") * 10}">' for i in range(1, 10))
    ours.write(
        "bomb.xml",
        f'<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol0 "lol">{lol}]>\n'
        "<plps:achieve_plp name='bomb' xmlns:plps='PLP-schemas'>&lol9;</plps:achieve_plp>\n",
    )
    t = time.perf_counter()
    e = err(ours, "bomb.xml", 2)
    assert time.perf_counter() - t < 1.0
    assert "DTD" in str(e) and "not allowed" in str(e)


def test_external_entity_refused(ours: Folder):
    ours.write(
        "xxe.xml",
        '<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]>\n'
        "<r>&x;</r>\n",
    )
    e = err(ours, "xxe.xml", 2)
    assert "DTD" in str(e) and "external" in str(e)
    assert "root:" not in str(e)


def test_undeclared_entity_refused(ours: Folder):
    line = ours.edit(
        "push_button.xml",
        '<field value="?near_elevator"/>\n    </predicate_effect>',
        '<field value="&secret;"/>\n    </predicate_effect>',
    )
    e = err(ours, "push_button.xml", line)
    assert "undefined entity" in str(e)


def test_oversized_file_refused(ours: Folder):
    ours.write("huge.xml", "<a>" + " " * (MAX_XML_BYTES + 1) + "</a>")
    e = err(ours, "huge.xml")
    assert "larger than the" in str(e) and "byte limit" in str(e)


# ----------------------------------------------------------------------------- document level
def test_unknown_element_with_did_you_mean(ours: Folder):
    line = ours.edit("pick_unknown.xml", "<preconditions>", "<precondition>")
    ours.edit("pick_unknown.xml", "</preconditions>", "</precondition>")
    e = err(ours, "pick_unknown.xml", line)
    assert "unknown element <precondition> inside <achieve_plp>" in str(e)
    assert "did you mean 'preconditions'?" in str(e)


def test_unknown_element_in_documentation_part(ours: Folder):
    line = ours.edit("sense_object.xml", "<normal>", "<gaussian>")
    ours.edit("sense_object.xml", "</normal>", "</gaussian>")
    e = err(ours, "sense_object.xml", line)
    assert "unknown element <gaussian> inside <distribution>" in str(e)
    assert "expected: exp, gamma, normal, other_dist, uniform" in str(e)


def test_unknown_attribute_with_did_you_mean(ours: Folder):
    line = ours.edit(
        "pick_unknown.xml",
        '<predicate_effect name="holding" effecting_upon',
        '<predicate_effect name="holding" effecting_uppon',
    )
    e = err(ours, "pick_unknown.xml", line)
    assert "unknown attribute 'effecting_uppon' on <predicate_effect>" in str(e)
    assert "did you mean 'effecting_upon'?" in str(e)


def test_bad_effecting_upon_value(ours: Folder):
    line = ours.edit(
        "pick_unknown.xml",
        'name="holding" effecting_upon="success"',
        'name="holding" effecting_upon="succes"',
    )
    e = err(ours, "pick_unknown.xml", line)
    assert "effecting_upon='succes': expected one of always, success, failure" in str(e)
    assert "did you mean 'success'?" in str(e)


def test_probability_outside_unit_interval(ours: Folder):
    line = ours.edit(
        "pick_unknown.xml", '<probability value="0.93"/>', '<probability value="1.3"/>'
    )
    e = err(ours, "pick_unknown.xml", line)
    assert "probability 1.3 is outside [0, 1]" in str(e)


def test_probability_not_a_number(ours: Folder):
    line = ours.edit(
        "sense_object.xml", '<probability value="0.01"/>', '<probability value="low"/>'
    )
    e = err(ours, "sense_object.xml", line)
    assert "probability value='low': expected a number in [0, 1]" in str(e)


def test_choice_weights_over_one(ours: Folder):
    ours.edit("environment_armadillo.xml", 'option weight="0.4"', 'option weight="0.6"')
    text = (ours.path / "environment_armadillo.xml").read_text()
    line = text[: text.index('<choice type="percents">')].count("\n") + 1
    e = err(ours, "environment_armadillo.xml", line)
    assert "the option weights of this choice sum to 1.2, more than 1" in str(e)


def test_choice_weights_under_one_without_free_option(ours: Folder):
    ours.edit("environment_armadillo.xml", 'option weight="0.4"', 'option weight="0.3"')
    e = err(ours, "environment_armadillo.xml")
    assert "sum to 0.9, not 1" in str(e) and "leave one option without a weight" in str(e)


def test_file_name_differs_from_plp_name(ours: Folder):
    (ours.path / "pick_unknown.xml").rename(ours.path / "pick.xml")
    e = err(ours, "pick.xml", 3)
    assert "the PLP is named 'pick_unknown' but its file is 'pick.xml'" in str(e)
    assert "rename the file to 'pick_unknown.xml'" in str(e)


def test_environment_name_differs_from_file(ours: Folder):
    (ours.path / "environment_armadillo.xml").rename(ours.path / "environment_x.xml")
    e = err(ours, "environment_x.xml", 8)
    assert "named 'environment_armadillo' but its file is 'environment_x.xml'" in str(e)


def test_environment_rename_advice_keeps_the_model_findable(ours: Folder):
    """environment.xml with name="drawers": renaming to drawers.xml would hide the model from
    the loader (it looks for environment*.xml); the advice is to set the name, and it works."""
    from rospomdp.io.loader import load_model

    (ours.path / "environment_armadillo.xml").rename(ours.path / "environment.xml")
    ours.edit("environment.xml", 'name="environment_armadillo"', 'name="drawers"')
    with pytest.raises(ModelError) as info:
        load_model(ours.path)
    hint = info.value.hint or ""
    assert "drawers.xml" not in hint
    assert hint.startswith('set name="environment"'), hint
    ours.edit("environment.xml", 'name="drawers"', 'name="environment"')
    assert load_model(ours.path).actions


def test_environment_rename_advice_when_the_name_is_findable(ours: Folder):
    (ours.path / "environment_armadillo.xml").rename(ours.path / "env.xml")
    with pytest.raises(ModelError) as info:
        read_plp_folder(ours.path)
    assert (info.value.hint or "").startswith("rename the file to 'environment_armadillo.xml'")


def test_bad_horizon(ours: Folder):
    ours.edit("environment_armadillo.xml", 'horizon="15"', 'horizon="fifteen"')
    e = err(ours, "environment_armadillo.xml", 8)
    assert "horizon='fifteen': expected a whole number" in str(e)


# ----------------------------------------------------------------------------- names and types
def test_undefined_state_variable_in_precondition(ours: Folder):
    line = ours.edit(
        "pick_unknown.xml",
        '<predicate_condition name="pickable">',
        '<predicate_condition name="pickabel">',
    )
    e = err(ours, "pick_unknown.xml", line)
    assert "undefined state variable 'pickabel'" in str(e)
    assert "did you mean 'pickable'?" in str(e)


def test_undefined_object_in_goal(ours: Folder):
    line = ours.edit(
        "environment_armadillo.xml", '<field value="$auditorium"/>', '<field value="$auditorum"/>'
    )
    e = err(ours, "environment_armadillo.xml", line)
    assert "undefined object 'auditorum'" in str(e) and "did you mean 'auditorium'?" in str(e)


def test_undefined_object_in_initial_state(ours: Folder):
    line = ours.edit(
        "environment_armadillo.xml",
        '<state_variable type="pickable"><param name="can"/>',
        '<state_variable type="pickable"><param name="cann"/>',
    )
    e = err(ours, "environment_armadillo.xml", line)
    assert "undefined object 'cann' (argument 1 of 'pickable', a 'obj')" in str(e)
    assert "did you mean 'can'?" in str(e)


def test_undefined_variable(ours: Folder):
    line = ours.edit(
        "pick_unknown.xml",
        '<predicate_condition name="pickable"><field value="?obj"/>',
        '<predicate_condition name="pickable"><field value="?ob"/>',
    )
    e = err(ours, "pick_unknown.xml", line)
    assert "argument 1 of 'pickable' is ?ob, which is not a parameter of 'pick_unknown'" in str(e)
    assert "did you mean '?obj'?" in str(e)


def test_argument_of_wrong_type_variable(ours: Folder):
    line = ours.edit(
        "pick_unknown.xml",
        '<predicate_condition name="near"><field value="?robot"/><field value="?location"/>',
        '<predicate_condition name="near"><field value="?robot"/><field value="?obj"/>',
    )
    e = err(ours, "pick_unknown.xml", line)
    assert (
        "argument 2 of 'near' is ?obj, of type 'obj', but a 'discrete_location' is expected there"
    ) in str(e)


def test_argument_of_wrong_type_object(ours: Folder):
    line = ours.edit(
        "environment_armadillo.xml",
        '<field value="$armadillo"/><field value="$near_elevator1"/>',
        '<field value="$armadillo"/><field value="$can"/>',
    )
    e = err(ours, "environment_armadillo.xml", line)
    assert (
        "argument 2 of 'near' is $can, an object of type 'obj', but a 'discrete_location'" in str(e)
    )


def test_wrong_arity(ours: Folder):
    line = ours.edit(
        "pick_unknown.xml",
        '<predicate_condition name="hand_empty"><field value="?robot"/>',
        '<predicate_condition name="hand_empty"><field value="?robot"/><field value="?obj"/>',
    )
    e = err(ours, "pick_unknown.xml", line)
    assert "'hand_empty' takes 1 argument(s) (robot), got 2" in str(e)


def test_undefined_parameter_type(ours: Folder):
    line = ours.edit(
        "pick_unknown.xml",
        '<param name="?obj"><field value="obj"/>',
        '<param name="?obj"><field value="object_type"/>',
    )
    e = err(ours, "pick_unknown.xml", line)
    assert "execution parameter ?obj: undefined type 'object_type'" in str(e)


def test_effect_on_constant(ours: Folder):
    line = ours.edit(
        "push_button.xml",
        '<predicate_effect name="door_is_open"',
        '<predicate_effect name="is_elevator"',
    )
    e = err(ours, "push_button.xml", line)
    assert "'is_elevator' is a constant" in str(e) and "cannot change it" in str(e)


def test_constant_in_initial_state(ours: Folder):
    line = ours.edit(
        "environment_armadillo.xml",
        '<state_variable type="pickable"><param name="can"/>',
        '<state_variable type="is_elevator"><param name="corridor"/>',
    )
    e = err(ours, "environment_armadillo.xml", line)
    assert "'is_elevator' is a constant" in str(e) and "<assign_constants_values>" in str(e)


# ----------------------------------------------------------------------------- unsupported
def test_formula_condition_in_precondition_refused(ours: Folder):
    line = (
        ours.edit(
            "pick_unknown.xml",
            "<preconditions>",
            '<preconditions>\n    <formula_condition key_description="arm_free">'
            '<expression value="arm_load"/><operator type="="/><expression value="0"/>'
            "</formula_condition>",
        )
        + 1
    )
    e = err(ours, "pick_unknown.xml", line)
    assert (
        '<formula_condition key_description="arm_free"> in the preconditions of '
        "'pick_unknown' cannot be modelled" in str(e)
    )
    assert "declare a boolean state variable" in str(e)


def test_non_boolean_assignment_refused(ours: Folder):
    line = (
        ours.edit(
            "push_button.xml",
            "<side_effects>",
            '<side_effects>\n    <assignment_effect key_description="k"><param name="near">'
            '<field value="?robot"/><field value="?near_elevator"/></param>'
            '<expression value="x + 1"/></assignment_effect>',
        )
        + 1
    )
    e = err(ours, "push_button.xml", line)
    assert "assignment of the expression 'x + 1' to 'near' cannot be modelled" in str(e)


def test_non_boolean_state_variable_refused(ours: Folder):
    line = ours.edit(
        "environment_armadillo.xml",
        'name="pickable" is_constant="false" type="boolean"',
        'name="pickable" is_constant="false" type="integer"',
    )
    e = err(ours, "environment_armadillo.xml", line)
    assert "only boolean state variables are supported" in str(e)


def test_action_named_condition_on_another_action(ours: Folder):
    line = ours.edit(
        "push_button.xml",
        '<predicate_effect name="door_is_open" effecting_upon="success">\n'
        '      <field value="?near_elevator"/>\n    </predicate_effect>',
        '<conditional_effect><predicate_condition name="pick_unknown"><field value="?robot"/>'
        '</predicate_condition><predicate_effect name="door_is_open">'
        '<field value="?near_elevator"/></predicate_effect></conditional_effect>',
    )
    e = err(ours, "push_button.xml", line)
    assert "conditioned on another action 'pick_unknown'" in str(e)


def test_missing_environment_file(ours: Folder):
    (ours.path / "environment_armadillo.xml").unlink()
    with pytest.raises(ModelError, match="no environment file in this folder"):
        read_plp_folder(ours.path)


def test_two_environment_files(ours: Folder):
    text = (ours.path / "environment_armadillo.xml").read_text()
    ours.write(
        "environment_b.xml", text.replace('name="environment_armadillo"', 'name="environment_b"')
    )
    with pytest.raises(ModelError, match="more than one environment file"):
        read_plp_folder(ours.path)


def test_unknown_root(ours: Folder):
    ours.write("notes.xml", "<?xml version='1.0'?>\n<achieve name='x'/>\n")
    e = err(ours, "notes.xml", 2)
    assert "unknown root element <achieve>" in str(e)


def test_read_plp_file_rejects_environment(ours: Folder):
    with pytest.raises(ModelError, match="not a PLP file"):
        read_plp_file(ours.path / "environment_armadillo.xml")


# ----------------------------------------------------------------------------- documentation-only
MAINTAIN = """<?xml version="1.0" encoding="utf-8"?>
<plps:maintain_plp name="keep_can_upright" version="1.0" action_cost="3" xmlns:plps="PLP-schemas">
  <parameters><execution_parameters/></parameters>
  <maintained_condition>
    <predicate_condition name="holding"><field value="$armadillo"/><field value="$can"/></predicate_condition>
    <initially_true/>
  </maintained_condition>
  <success_probability><probability value="0.9"/></success_probability>
</plps:maintain_plp>
"""


def test_maintain_plp_is_an_action(ours: Folder):
    ours.write("keep_can_upright.xml", MAINTAIN)
    folder = read_plp_folder_full(ours.path)
    assert "keep_can_upright" in folder.model.actions  # type: ignore[union-attr]
    assert any(d.__class__.__name__ == "MaintainDoc" for d in folder.documents)
    assert not any("documentation only" in n and "Maintain" in n for n in folder.notes)


def test_maintain_plp_is_still_validated(ours: Folder):
    ours.write("keep_can_upright.xml", MAINTAIN.replace('value="0.9"', 'value="9"'))
    e = err(ours, "keep_can_upright.xml", 8)
    assert "probability 9 is outside [0, 1]" in str(e)


# ----------------------------------------------------------------------------- penalty
def test_invalid_penalty_sources(ours: Folder):
    assert read_plp_folder(ours.path).invalid_penalty == -3400
    assert read_plp_folder(ours.path, invalid_penalty=-7).invalid_penalty == -7
    ours.edit("environment_armadillo.xml", 'invalid_action_penalty="-3400"', "")
    assert read_plp_folder(ours.path).invalid_penalty == -400


def test_error_message_is_one_line(ours: Folder):
    ours.edit(
        "pick_unknown.xml",
        '<predicate_condition name="pickable">',
        '<predicate_condition name="pickabel">',
    )
    e = err(ours)
    assert "\n" not in str(e)
    assert re.match(r".*pick_unknown\.xml:\d+: <predicate_condition name=\"pickabel\">: ", str(e))
