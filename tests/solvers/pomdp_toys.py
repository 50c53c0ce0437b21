"""Hand-written numba models that follow ``rospomdp.compile.api`` exactly, with their exact
tables for oracle computations (exact Bayes, exact finite-horizon values).

* Tiger (terminal variant): state [tiger] (0 left, 1 right); listen (-1, 85% correct),
  open-left / open-right (+10 if the tiger is behind the other door, -100 otherwise; ends).
* FindCan: a robot at location 1 of {0, 1, 2}; the can is at 1 (p 0.6) or 2 (p 0.4);
  state [robot, can, holding]. Actions move(0..2) (legal if elsewhere), sense (legal at 1 or 2;
  "seen" with p 0.8 if the can is there, 0.2 if not), pick (legal iff the can is here: hidden
  state!). Each action costs 10; picking pays 100 and ends; an invalid action costs 1000.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from rospomdp.compile.api import INIT_SIG, LEGAL_SIG, STEP_SIG
from rospomdp.compile.rng import rand01, randint

# ---- Tiger ---------------------------------------------------------------------------------
TIGER_ACC = 0.85


@njit(STEP_SIG, cache=True)
def tiger_step(s, a, out, rng):  # pragma: no cover - compiled
    out[0] = s[0]
    if a == 0:
        o = s[0] if rand01(rng) < TIGER_ACC else 1 - s[0]
        return o, -1.0, False
    opened = a - 1  # door 0 = left, 1 = right
    r = -100.0 if opened == s[0] else 10.0
    return 0, r, True


@njit(LEGAL_SIG, cache=True)
def tiger_legal(s, a):  # pragma: no cover - compiled
    return True


@njit(INIT_SIG, cache=True)
def tiger_init(out, rng):  # pragma: no cover - compiled
    out[0] = randint(rng, 2)


# ---- FindCan -------------------------------------------------------------------------------
FC_SENSE_ACC = 0.8
FC_P_CAN1 = 0.6
FC_COST = 10.0
FC_GOAL = 100.0
FC_INVALID = -1000.0
FC_SENSE = 3
FC_PICK = 4


@njit(LEGAL_SIG, cache=True)
def findcan_legal(s, a):  # pragma: no cover - compiled
    if a < 3:
        return s[0] != a
    if a == 3:
        return s[0] != 0
    return s[0] == s[1] and s[2] == 0


@njit(STEP_SIG, cache=True)
def findcan_step(s, a, out, rng):  # pragma: no cover - compiled
    out[0] = s[0]
    out[1] = s[1]
    out[2] = s[2]
    if not findcan_legal(s, a):
        return -1, FC_INVALID, False
    if a < 3:
        out[0] = a
        return 0, -FC_COST, False
    if a == 3:
        here = s[0] == s[1]
        u = rand01(rng)
        seen = u < FC_SENSE_ACC if here else u < 1.0 - FC_SENSE_ACC
        return 1 if seen else 0, -FC_COST, False
    out[2] = 1
    return 0, FC_GOAL - FC_COST, True


@njit(INIT_SIG, cache=True)
def findcan_init(out, rng):  # pragma: no cover - compiled
    out[0] = 1
    out[1] = 1 if rand01(rng) < FC_P_CAN1 else 2
    out[2] = 0


# ---- Stuck: nothing is ever legal (the planner's fallback) ---------------------------------
@njit(LEGAL_SIG, cache=True)
def stuck_legal(s, a):  # pragma: no cover - compiled
    return False


@njit(STEP_SIG, cache=True)
def stuck_step(s, a, out, rng):  # pragma: no cover - compiled
    out[0] = s[0]
    return -1, -5.0, False


@njit(INIT_SIG, cache=True)
def stuck_init(out, rng):  # pragma: no cover - compiled
    out[0] = 0


# ---- Boxed: one state; every action keeps it (check 0, bump -100, sense -1) --------------
BOXED_R = (0.0, -100.0, -1.0)


@njit(LEGAL_SIG, cache=True)
def boxed_legal(s, a):  # pragma: no cover - compiled
    return True


@njit(STEP_SIG, cache=True)
def boxed_step(s, a, out, rng):  # pragma: no cover - compiled
    out[0] = s[0]
    if a == 0:
        return 0, 0.0, False
    if a == 1:
        return 0, -100.0, False
    return 0, -1.0, False


# ---- Sparse: 8 actions, legal ones depend on the state (rollout sampler test) --------------
# state [mode, last action]; the step records the action it was given.
@njit(LEGAL_SIG, cache=True)
def sparse_legal(s, a):  # pragma: no cover - compiled
    if s[0] == 0:
        return a == 1 or a == 4 or a == 6
    return a != 3


@njit(STEP_SIG, cache=True)
def sparse_step(s, a, out, rng):  # pragma: no cover - compiled
    out[0] = s[0]
    out[1] = a
    if not sparse_legal(s, a):
        return -1, -1.0, False
    return 0, 0.0, False


#: SolverConfig fields of plain POMCP (no model priors, c from the one-step reward spread,
#: uniform rollouts), for the tests that check its exact mechanics
PLAIN = {"prior_visits": 0, "ucb_c_mode": "reward", "ucb_c_scale": 1.0, "rollout_noop_redraws": 0}


@dataclass
class Toy:
    """The ``CompiledLike`` face of a hand-written model."""

    name: str
    step: Any
    legal: Any
    init: Any
    n_actions: int
    state_size: int
    discount: float
    horizon: int
    action_names: tuple[str, ...]
    state_names: tuple[str, ...] = ()
    extra: dict = field(default_factory=dict)


def tiger(horizon: int = 4, discount: float = 0.95) -> Toy:
    return Toy(
        "tiger",
        tiger_step,
        tiger_legal,
        tiger_init,
        3,
        1,
        discount,
        horizon,
        ("listen", "open_left", "open_right"),
        ("tiger_right",),
    )


def findcan(horizon: int = 10, discount: float = 0.95) -> Toy:
    return Toy(
        "findcan",
        findcan_step,
        findcan_legal,
        findcan_init,
        5,
        3,
        discount,
        horizon,
        ("move(0)", "move(1)", "move(2)", "sense", "pick"),
        ("robot", "can", "holding"),
    )


def tiger_exact_q(b_right: float, horizon: int, gamma: float) -> np.ndarray:
    """Exact finite-horizon Q(b, a) of the terminal Tiger (b_right = P(tiger right))."""

    def v(b: float, h: int) -> float:
        return 0.0 if h == 0 else float(q(b, h).max())

    def q(b: float, h: int) -> np.ndarray:
        out = np.empty(3)
        cont = 0.0
        for o in (0, 1):
            like_r = TIGER_ACC if o == 1 else 1 - TIGER_ACC
            like_l = TIGER_ACC if o == 0 else 1 - TIGER_ACC
            po = b * like_r + (1 - b) * like_l
            if po > 0:
                cont += po * v(b * like_r / po, h - 1)
        out[0] = -1.0 + gamma * cont
        out[1] = (1 - b) * -100.0 + b * 10.0  # open left: tiger left (1 - b) eats
        out[2] = b * -100.0 + (1 - b) * 10.0
        return out

    return q(b_right, horizon)


def boxed() -> Toy:
    return Toy("boxed", boxed_step, boxed_legal, stuck_init, 3, 1, 0.95, 5,
               ("check", "bump", "sense"))  # fmt: skip


def stuck() -> Toy:
    return Toy("stuck", stuck_step, stuck_legal, stuck_init, 2, 1, 0.95, 5, ("noop", "wait"))
