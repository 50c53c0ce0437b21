"""Any rospomdp model as a Gymnasium environment: ``rospomdp.gym.make(MODEL)``.

An action is the index of a ground action (``env.action_names``); an observation is the index
of an observation symbol (``env.observation_symbols``: ``none`` first, the observation of
``reset``, then ``invalid``, then every symbol any action can report). The hidden state is
never shown: that is what makes it a POMDP. A thin adapter over the compiled model and the
simulated world of ``rospomdp.execution.world``; the environment is registered with Gymnasium
as ``rospomdp/POMDP-v0`` (``gymnasium.make("rospomdp/POMDP-v0", model=MODEL)``).
"""

from __future__ import annotations

from rospomdp.gym.env import ENV_ID, POMDPEnv, make

__all__ = ["ENV_ID", "POMDPEnv", "make"]
