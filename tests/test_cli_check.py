"""``rospomdp check``: the summary of both ARMadillo folders, --json, and errors as one line."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from rospomdp.cli import main
from tests.io.plp.conftest import ICAPS, OURS, REF

needs_reference = pytest.mark.skipif(not REF.is_dir(), reason="reference PLP files not present")


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def comparable(summary: dict) -> dict:
    """The summary without what names the files it was read from."""
    return {k: v for k, v in summary.items() if k not in ("name", "sources", "notes")}


def test_check_ours_text(capsys):
    code, out, err = run(capsys, "check", str(OURS))
    assert code == 0, err
    assert "discrete_location (8): lab211, outside_lab211, auditorium, corridor" in out
    assert "actions: 360 ground before pruning, 307 after" in out
    assert "robot_navigation(armadillo,corner_area,outside_lab211)" in out
    assert "robot_navigation(armadillo,lab211,corridor)" not in out
    assert "ground: 16 -> 1\n      push_button(armadillo,near_elevator1,up)" in out
    assert "initial belief: 2 world(s)" in out
    assert "world 1  p=0.6: object_at(can,corridor)" in out
    assert "world 2  p=0.4: object_at(can,outside_lab211)" in out
    assert "obsrv_sense_object: failure, observed_false, observed_true" in out
    assert "reward 1400 (once, ends the episode)" in out
    assert "invalid action: penalty -3400" in out
    assert "horizon: 15   discount: 0.99" in out
    assert out.rstrip().endswith("model OK")


def test_check_json_parses(capsys):
    code, out, _ = run(capsys, "check", str(OURS), "--json")
    assert code == 0
    s = json.loads(out)
    assert s["ground_actions"] == {"before": 360, "after": 307}
    assert len(s["types"]["discrete_location"]) == 8
    assert [w["probability"] for w in s["initial_belief"]["worlds"]] == [0.6, 0.4]
    nav = next(a for a in s["actions"] if a["name"] == "robot_navigation")
    assert nav["ground_before"] == 64 and nav["ground_after"] == 26
    assert s["horizon"] == 15 and s["discount"] == 0.99 and s["invalid_penalty"] == -3400


@needs_reference
def test_both_folders_same_summary(capsys):
    code, ours, _ = run(capsys, "check", str(OURS), "--json")
    assert code == 0
    code, paper, _ = run(capsys, "check", str(ICAPS), "--json", "--invalid-penalty", "-3400")
    assert code == 0
    a, b = json.loads(ours), json.loads(paper)
    assert comparable(a) == comparable(b)
    assert any("documentation only" in n for n in b["notes"])
    # without the override the paper's folder has the Solver's default penalty
    code, out, _ = run(capsys, "check", str(ICAPS), "--json")
    assert json.loads(out)["invalid_penalty"] == -400


def test_bad_folder_one_line_error(capsys, tmp_path):
    code, out, err = run(capsys, "check", str(tmp_path))
    assert code == 1 and out == ""  # 1: not a model
    assert err.count("\n") == 1 and err.startswith("error: ")
    assert "neither an environment*.xml" in err


def test_bad_model_file_error_names_file_and_line(capsys, tmp_path):
    folder = tmp_path / "m"
    shutil.copytree(OURS, folder)
    f = folder / "pick_unknown.xml"
    f.write_text(f.read_text().replace('name="pickable"', 'name="pickabel"'))
    code, out, err = run(capsys, "check", str(folder))
    assert code == 1 and out == ""  # a reader error is a fault of the model, like a check's
    lines = err.splitlines()
    assert len(lines) == 1
    assert "pick_unknown.xml:" in lines[0] and "undefined state variable 'pickabel'" in lines[0]
    assert "did you mean 'pickable'?" in lines[0]


def test_xml_bomb_via_cli(capsys, tmp_path):
    folder = tmp_path / "m"
    shutil.copytree(OURS, folder)
    (folder / "bomb.xml").write_text(
        '<?xml version="1.0"?>\n<!DOCTYPE a [<!ENTITY a "aaaa"><!ENTITY b "&a;&a;&a;&a;">]>\n'
        "<a>&b;</a>\n"
    )
    code, _, err = run(capsys, "check", str(folder))
    assert code == 1 and "bomb.xml:2:" in err and "DTD" in err and "Traceback" not in err


def test_maintain_plp_is_an_action(capsys, tmp_path):
    folder = tmp_path / "m"
    shutil.copytree(OURS, folder)
    (folder / "keep_upright.xml").write_text(
        '<?xml version="1.0"?>\n<plps:maintain_plp name="keep_upright" action_cost="1" '
        'xmlns:plps="PLP-schemas"><maintained_condition><predicate_condition name="pickable">'
        '<field value="$can"/></predicate_condition><initially_true/></maintained_condition>'
        '<success_probability><probability value="0.9"/></success_probability>'
        "</plps:maintain_plp>\n"
    )
    code, out, _ = run(capsys, "check", str(folder))
    assert code == 0
    assert "keep_upright" in out and "documentation only" not in out.split("keep_upright")[1]


def test_usage_error_exit_code(capsys):
    assert main(["check"]) == 2
    assert main(["nonsense"]) == 2
    capsys.readouterr()


def test_console_script_runs():
    r = subprocess.run(
        [sys.executable, "-m", "rospomdp.cli", "check", str(OURS)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert "model OK" in r.stdout


BAD_RDDL = """
domain bad {
  pvariables {
    p : { state-fluent, bool, default = false };
    a : { action-fluent, bool, default = false };
  };
  cpfs {
    p' = Bernoulli(1.5);
  };
  reward = if (p) then 1 else 0;
}
non-fluents nf_bad { domain = bad; }
instance bad_inst {
  domain = bad;
  non-fluents = nf_bad;
  max-nondef-actions = 1;
  horizon = 5;
  discount = 0.9;
}
"""


def test_model_check_failure_exits_1(capsys, tmp_path):
    (tmp_path / "bad.rddl").write_text(BAD_RDDL)
    code, out, err = run(capsys, "check", str(tmp_path))
    assert code == 1 and out == ""
    assert err.startswith("error: the model has 1 fault:")
    assert "bad.rddl:8:" in err and "probability 1.5 outside [0, 1]" in err
