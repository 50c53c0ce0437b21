"""``rospomdp eval/run --world-model``, ``rospomdp learn`` and ``eval --learn-every`` end to end
on ARMadillo and its true world (in-process through ``cli.main``; episodes in a worker)."""

from __future__ import annotations

import json

from rospomdp.cli import main

from .small_model import write_model

PAPER, TRUE = "examples/armadillo", "examples/armadillo-true-world"
FAST = ["--sims", "2000", "--root-particles", "500", "--workers", "1"]


def test_eval_learn_and_learn_every(capsys, tmp_path):
    logs = tmp_path / "logs"
    code = main(
        ["eval", PAPER, "--world-model", TRUE, "--episodes", "3", "--log-dir", str(logs), "--json"]
        + FAST
    )
    d = json.loads(capsys.readouterr().out)
    assert code == 0 and d["episodes"] == 3
    head = json.loads((logs / "episode-0.jsonl").read_text().split("\n")[0])
    assert head["world"] == {"option": None, "model": TRUE}
    steps = [json.loads(x) for x in (logs / "episode-0.jsonl").read_text().split("\n") if x]
    navs = [s for s in steps if s.get("action", "").startswith("robot_navigation")]
    navs = [s for s in navs if s["observation"] != "invalid"]
    assert navs and all(20 <= s["duration"] <= 40 for s in navs)  # the true world's runtime

    out = tmp_path / "learned"
    assert main(["learn", PAPER, str(logs), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "robot_navigation.success_probability" in text and "95% interval" in text
    assert (out / "learn-report.json").exists() and (out / "ros").is_dir()
    # the input is never overwritten; a second write into the same folder is refused
    assert main(["learn", PAPER, str(logs), "--out", str(out)]) == 2
    assert "not empty" in capsys.readouterr().err
    # logs of another model are refused unless that model is named
    assert main(["learn", TRUE, str(logs), "--out", str(tmp_path / "o2")]) == 2
    assert "--logs-model" in capsys.readouterr().err
    code = main(
        ["learn", TRUE, str(logs), "--out", str(tmp_path / "o3"), "--logs-model", PAPER, "--json"]
    )
    rep = json.loads(capsys.readouterr().out)
    assert code == 0 and rep["episodes_used"] == 3

    work = tmp_path / "online"
    code = main(
        ["eval", PAPER, "--world-model", TRUE, "--episodes", "4", "--learn-every", "2"]
        + ["--log-dir", str(work), "--json", "--seed", "5"]
        + FAST
    )
    curve = json.loads(capsys.readouterr().out)
    assert code == 0 and [b["block"] for b in curve["blocks"]] == [1, 2]
    assert curve["blocks"][0]["model"] == PAPER
    assert curve["blocks"][1]["model"] == str(work / "model-after-block-001")
    assert "robot_navigation.success_probability" in curve["blocks"][1]["parameters"]


def test_world_model_must_fit(capsys, tmp_path):
    other = write_model(tmp_path / "small")
    code = main(["run", PAPER, "--world-model", str(other), "--max-steps", "1"])
    assert code == 2
    err = capsys.readouterr().err
    assert "true-world model must have the same" in err
    assert main(["run", PAPER, "--world-model", str(tmp_path / "nope")]) == 2
