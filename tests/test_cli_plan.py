"""The planning and tooling subcommands, run in-process through ``cli.main``."""

import json

from rospomdp.cli import main


def test_run_prints_steps_and_summary(capsys, tmp_path):
    log = tmp_path / "ep.jsonl"
    code = main(
        [
            "run",
            "examples/armadillo",
            "--world",
            "1",
            "--sims",
            "1500",
            "--max-steps",
            "3",
            "--log",
            str(log),
            "--seed",
            "4",
        ]
    )
    out = capsys.readouterr().out
    assert code in (0, 3)  # 3: the step limit came before the goal
    assert "  1  " in out and "step limit" in out or "goal" in out
    assert log.exists() and log.read_text().count('"type": "step"') == 3


def test_run_json_and_bad_flag(capsys):
    code = main(["run", "examples/armadillo", "--sims", "500", "--max-steps", "2", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert code in (0, 3) and d["steps"] == 2
    assert main(["run", "examples/armadillo", "--rollout", "randm"]) == 2
    assert "did you mean 'random'" in capsys.readouterr().err


def test_eval_json(capsys):
    code = main(
        [
            "eval",
            "examples/armadillo",
            "--episodes",
            "2",
            "--workers",
            "1",
            "--sims",
            "500",
            "--max-steps",
            "4",
            "--json",
        ]
    )
    d = json.loads(capsys.readouterr().out)
    assert code == 0 and d["episodes"] == 2 and len(d["per_episode"]) == 2
    assert [e["seed"] for e in d["per_episode"]] == [0, 1]


def test_convert_then_check_the_rddl(capsys, tmp_path):
    out = tmp_path / "rddl"
    assert main(["convert", "examples/armadillo", "--to", "rddl", str(out)]) == 0
    assert (out / "domain.rddl").exists()
    capsys.readouterr()
    assert main(["check", str(out), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d is not None


def test_ros_scaffold(capsys, tmp_path):
    assert main(["ros", "scaffold", "examples/armadillo", str(tmp_path / "s")]) == 0
    assert (tmp_path / "s" / "mapping.yaml").exists()


def test_missing_model_is_a_usage_error(capsys):
    assert main(["run", "no/such/folder"]) == 2
    usage, error = capsys.readouterr().err.splitlines()[-2:]
    assert usage == "usage: rospomdp run MODEL [options]"
    assert error.startswith("error: argument MODEL: no such file or folder: no/such/folder")
