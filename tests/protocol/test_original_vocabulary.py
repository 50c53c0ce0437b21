"""The legacy listener answers in the original ROS-POMDP Solver's words (NOTES.md §5.3: its
parser knows ``true`` 1, ``false`` 0, ``success_false`` 1, ``success_true`` 2, ``invalid``, and
numbers), whatever raw value the robot's service returned."""

from __future__ import annotations

from pathlib import Path

from rospomdp.execution.dispatcher import model_observations
from rospomdp.io.loader import load_model
from rospomdp.protocol import legacy
from rospomdp.ros.legacy_server import VOCABULARY, original_word
from rospomdp.ros.mapping import load_mapping

ROOT = Path(__file__).resolve().parents[2]
ARMADILLO = ROOT / "examples" / "armadillo"
#: what the original Solver's parser accepts as an observation (besides numbers)
ORIGINAL_WORDS = {"true", "false", "success_true", "success_false", "invalid"}


def test_the_vocabulary_is_the_original_one():
    assert VOCABULARY == {
        "success": "true",
        "failure": "false",
        "observed_true": "success_true",
        "observed_false": "success_false",
        "invalid": "invalid",
    }
    assert original_word("left_door") == "left_door"  # an RDDL value is sent as it is


def test_every_armadillo_symbol_maps_to_an_original_word():
    """Each raw value of the ARMadillo mapping (``seen``, ``not_seen``, ``failed`` ...) and
    each observation symbol of the model becomes a word the original Solver parses, and the
    planner's own legacy client decodes that word back to the same symbol."""
    mapping = load_mapping(ARMADILLO / "ros" / "mapping.yaml")
    checked = 0
    for spec in mapping.actions.values():
        for raw, symbol in spec.values or ():
            word = original_word(symbol)
            assert word in ORIGINAL_WORDS, (spec.name, raw, symbol, word)
            assert legacy.decode_value(word, None) == symbol, (spec.name, word)
            checked += 1
    model = load_model(ARMADILLO)
    for schema, symbols in model_observations(model).items():
        for symbol in (*symbols, "invalid"):
            word = original_word(symbol)
            assert word in ORIGINAL_WORDS, (schema, symbol, word)
            assert legacy.decode_value(word, symbols) == symbol
            checked += 1
    assert checked >= 20
