"""``rospomdp.gym``: Gymnasium's own checker passes, seeding follows its conventions, and the
observations mean what the model says."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rospomdp.gym as rgym
from rospomdp.compile import compile_model
from rospomdp.errors import RospomdpError
from rospomdp.io.loader import load_model

ARM = "examples/armadillo"


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    return compile_model(load_model(ARM), cache_dir=tmp_path_factory.mktemp("compiled"))


@pytest.mark.parametrize("model", [ARM, "examples/armadillo-rddl"])
def test_check_env_passes_without_warnings(model, tmp_path):
    env = rgym.make(model, cache_dir=str(tmp_path), render_mode="ansi")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not [w for w in caught if "gymnasium" in str(w.filename)], [
        str(w.message) for w in caught
    ]


def test_spaces_name_the_model(compiled):
    env = rgym.POMDPEnv(compiled)
    assert env.action_space == gymnasium.spaces.Discrete(307)
    assert len(env.action_names) == 307 and env.action_names[0] == compiled.action_names[0]
    assert env.observation_symbols[:2] == ("none", "invalid")
    assert {"success", "failure", "observed_true", "observed_false"} <= set(env.observation_symbols)
    assert env.observation_space.n == len(env.observation_symbols)


def test_registered_with_gymnasium(compiled):
    env = gymnasium.make("rospomdp/POMDP-v0", model=compiled, world=1)
    obs, info = env.reset(seed=0)
    assert obs == 0 and info == {"observation": "none"}


def _episode(env, seed: int, actions: list[int]) -> list[tuple]:
    out = [env.reset(seed=seed)[0]]
    for a in actions:
        o, r, te, tr, info = env.step(a)
        out.append((int(o), r, te, tr, info["observation"]))
    return out


def test_same_seed_same_episode_and_unseeded_reset_continues(compiled):
    env = rgym.POMDPEnv(compiled)
    sense = compiled.action_index("sense_object(armadillo,can,near_elevator1)")
    go = compiled.action_index("robot_navigation(armadillo,near_elevator1,corridor)")
    look = compiled.action_index("sense_object(armadillo,can,corridor)")
    plan = [sense, go] + [look] * 12
    a, b = _episode(env, 7, plan), _episode(env, 7, plan)
    assert a == b
    seqs = set()
    env.reset(seed=3)
    for _ in range(6):  # unseeded resets draw new episodes from np_random
        seqs.add(tuple(_episode(env, None, plan)))  # type: ignore[arg-type]
    assert len(seqs) > 1


@pytest.mark.parametrize("world, p_true", [(1, 0.99 * 0.8), (2, 0.99 * 0.2)])
def test_observations_follow_the_model(compiled, world, p_true):
    """Sensing where the robot is not is invalid, at the model's penalty; at the corridor it
    says observed_true with the model's probability (sense_object.xml: observes w.p. 0.99,
    correctly w.p. 0.8; world 1 has the can there, world 2 not): a binomial test."""
    from scipy import stats

    env = rgym.POMDPEnv(compiled, world=world, max_steps=1000)
    env.reset(seed=11)
    far = compiled.action_index("sense_object(armadillo,can,corridor)")
    o, r, *_, info = env.step(far)
    assert info["observation"] == "invalid" and env.observation_symbols[o] == "invalid"
    assert r == compiled.invalid_penalty
    env.step(compiled.action_index("robot_navigation(armadillo,near_elevator1,corridor)"))
    seen = [env.step(far)[4]["observation"] for _ in range(600)]
    assert stats.binomtest(seen.count("observed_true"), 600, p_true).pvalue > 1e-3


def test_truncation_at_max_steps_and_render(compiled):
    env = rgym.POMDPEnv(compiled, max_steps=2, render_mode="ansi")
    env.reset(seed=0)
    a = compiled.action_index("sense_object(armadillo,can,near_elevator1)")
    assert env.step(a)[3] is False
    _, _, terminated, truncated, _ = env.step(a)
    assert (terminated, truncated) == (False, True)
    assert env.render().startswith("t=2 sense_object(armadillo,can,near_elevator1) ->")


def test_planning_through_the_env_reaches_the_goal(compiled):
    """POMCP driven by the env's observation symbols fetches the can in world 1: the goal
    step terminates the episode and pays the goal reward."""
    from rospomdp.belief import ParticleBelief
    from rospomdp.solvers import SolverConfig, make_planner

    env = rgym.POMDPEnv(compiled, world=1)
    env.reset(seed=0)
    belief = ParticleBelief.from_initial(compiled, 200, 0)
    planner = make_planner("pomcp", compiled, SolverConfig(sims_per_move=4000, seed=0))
    terminated = truncated = False
    r = 0.0
    while not (terminated or truncated):
        a, _ = planner.plan(belief)
        _, r, terminated, truncated, info = env.step(a)
        belief.update(a, info["observation"])
        planner.update(a, info["obs_id"])
        assert info["obs_id"] == compiled.obs_id(a, info["observation"])
    assert terminated and r > 1000  # the goal's 1400 minus the last step's cost


def test_bad_inputs_are_typed_errors(compiled):
    env = rgym.POMDPEnv(compiled)
    with pytest.raises(RospomdpError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(RospomdpError, match="Discrete"):
        env.step(307)
    with pytest.raises(RospomdpError, match="--world 5"):
        rgym.POMDPEnv(compiled, world=5)
    assert np.issubdtype(type(env.reset(seed=1)[0]), np.integer)
