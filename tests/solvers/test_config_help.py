"""Planner flag help comes from the config fields' metadata: one distinct text per flag, no
markup, every default and every choice shown; each planner's settings in its own config."""

from __future__ import annotations

import argparse
import dataclasses

from rospomdp.cli.plan import add_solver_args, solver_config
from rospomdp.solvers import DespotConfig, SolverConfig


def _actions() -> list[argparse.Action]:
    p = argparse.ArgumentParser()
    add_solver_args(p)
    return [a for a in p._actions if a.option_strings and a.dest != "help"]


def test_every_field_has_its_own_help_with_default_and_no_markup():
    acts = _actions()
    helps = [a.help or "" for a in acts]
    assert len(set(helps)) == len(helps)  # e.g. --ucb-c and --ucb-c-scale differ
    for a, h in zip(acts, helps, strict=True):
        assert "``" not in h and "default:" in h, a.option_strings
    for cls in (SolverConfig, DespotConfig):
        for f in dataclasses.fields(cls):
            if f.name not in ("despot", "extra"):
                assert f.metadata.get("help"), f.name


def test_choices_are_listed():
    by_flag = {a.option_strings[0]: a for a in _actions()}
    assert by_flag["--rollout"].metavar == "{random,random-legal,mdp}"
    assert by_flag["--despot-lower"].metavar == "{table,rollout,repeat,best,auto}"
    assert "pomcp" in (by_flag["--solver"].choices or ())


def test_flags_build_both_configs():
    p = argparse.ArgumentParser()
    p.add_argument("--seed", type=int, default=0)
    add_solver_args(p)
    ns = p.parse_args(
        ["--solver", "despot", "--despot-scenarios", "64", "--despot-lam", "0.5", "--threads",
         "2", "--sims", "10", "--prior-visits", "none"]
    )  # fmt: skip
    cfg = solver_config(ns)
    assert cfg.despot == DespotConfig(scenarios=64, lam=0.5)
    assert cfg.threads == 2 and cfg.sims_per_move == 10 and cfg.prior_visits is None
    assert solver_config(p.parse_args([])).despot == DespotConfig()
