"""Planner flag help comes from the config fields' metadata: one distinct text per flag, no
markup, every default and every choice shown; each planner's settings in its own config."""

from __future__ import annotations

import argparse
import dataclasses

from rospomdp.cli.plan import add_solver_args, solver_config
from rospomdp.solvers import DespotConfig, PomcpConfig, SolverConfig

#: every planner flag, as scripts and docs use them: the names must not change
FLAGS = {
    "--solver", "--time", "--sims", "--particles", "--max-depth", "--root-replay-tries",
    "--budget-clock", "--fallback", "--legal-tries", "--legal-cache", "--mdp-max-states",
    "--mdp-samples", "--max-invalid-risk", "--threads",
    "--ucb-c", "--ucb-c-scale", "--ucb-c-mode", "--rollout", "--candidates", "--max-nodes",
    "--max-edges", "--root-particles", "--reuse-tree", "--prior-visits", "--prior-states",
    "--mdp-leaf", "--rollout-noop-redraws",
    "--despot-scenarios", "--despot-lam", "--despot-xi", "--despot-depth", "--despot-lower",
    "--despot-gap", "--despot-exact-scenarios", "--despot-max-nodes", "--despot-pool-mb",
    "--despot-abstraction-states",
}  # fmt: skip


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
    for cls in (SolverConfig, PomcpConfig, DespotConfig):
        for f in dataclasses.fields(cls):
            if f.name not in ("pomcp", "despot", "extra"):
                assert f.metadata.get("help"), f.name


def test_flags_keep_their_names_and_each_planner_has_its_group():
    p = argparse.ArgumentParser()
    add_solver_args(p)
    flags = [f for a in _actions() for f in a.option_strings]
    assert len(flags) == len(set(flags)) and set(flags) == FLAGS
    groups = {g.title: {f for a in g._group_actions for f in a.option_strings} for g in
              p._action_groups}  # fmt: skip
    pomcp = next(v for k, v in groups.items() if k and k.startswith("POMCP"))
    despot = next(v for k, v in groups.items() if k and k.startswith("DESPOT"))
    assert pomcp == {"--" + f.name.replace("_", "-") for f in dataclasses.fields(PomcpConfig)}
    assert all(f.startswith("--despot-") for f in despot)
    shared = next(v for k, v in groups.items() if k and k.startswith("planner"))
    assert "--max-invalid-risk" in shared and "--threads" in shared and not shared & pomcp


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
         "2", "--sims", "10", "--prior-visits", "none", "--max-nodes", "4096", "--ucb-c", "3",
         "--max-invalid-risk", "0.05", "--reuse-tree", "false"]
    )  # fmt: skip
    cfg = solver_config(ns)
    assert cfg.despot == DespotConfig(scenarios=64, lam=0.5)
    assert cfg.pomcp == PomcpConfig(max_nodes=4096, ucb_c=3.0, reuse_tree=False)
    assert cfg.threads == 2 and cfg.sims_per_move == 10 and cfg.max_invalid_risk == 0.05
    default = solver_config(p.parse_args([]))
    assert default.despot == DespotConfig() and default.pomcp == PomcpConfig()
    assert default.max_invalid_risk is None


def test_flat_settings_fill_the_planner_configs():
    cfg = SolverConfig.from_settings({"rollout": "random", "threads": 2, "max_invalid_risk": 0.1})
    assert cfg == SolverConfig(threads=2, max_invalid_risk=0.1, pomcp=PomcpConfig(rollout="random"))
    assert (
        "prior_states" in SolverConfig.setting_names()
        and "pomcp" not in SolverConfig.setting_names()
    )
