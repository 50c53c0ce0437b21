"""Shared helpers of the RDDL tests: small RDDL texts and a two-sample distribution check."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from scipy.stats import chi2_contingency

from tests.reference import REF

TOY = REF / "ROS-POMDP-Examples/examples"
TOY_PROB = TOY / "RDDL with probabilistic initial state"
TOY_CONVERTER = (
    TOY
    / "PLPs with Environment file"
    / "PLP-Converter output for PLPs with environment file (RDDLs) "
)

DOMAIN = """domain tiny {
  types {
    box : object;
    grade : {@low, @high};
  };
  pvariables {
    P : { non-fluent, real, default = 0.3 };
    open(box) : { state-fluent, bool, default = false };
    lvl : { state-fluent, grade, default = @low };
    seen(box) : { observ-fluent, bool };
    poke(box) : { action-fluent, bool, default = false };
  };
  cpfs {
    open'(?b) = if (poke(?b)) then Bernoulli(P) else open(?b);
    lvl' = if (exists_{?b : box} [open'(?b)]) then @high else lvl;
    seen(?b) = open'(?b) ^ Bernoulli(0.9);
  };
  reward = (sum_{?b : box} [open(?b)]) - 0.5 * (sum_{?b : box} [poke(?b)]);
  action-preconditions {
    forall_{?b : box} [poke(?b) => ~open(?b)];
  };
}
"""

INSTANCE = """non-fluents tiny_nf {
  domain = tiny;
  objects { box : {b1, b2, b3}; };
  non-fluents { P = 0.6; };
}
instance tiny_inst {
  domain = tiny;
  non-fluents = tiny_nf;
  init-state { open(b2) = true; };
  max-nondef-actions = 1;
  horizon = 20;
  discount = 0.9;
}
"""


def write(tmp: Path, domain: str = DOMAIN, instance: str = INSTANCE) -> Path:
    """A folder with ``domain.rddl`` and ``instance.rddl``."""
    tmp.mkdir(parents=True, exist_ok=True)
    (tmp / "domain.rddl").write_text(domain)
    (tmp / "instance.rddl").write_text(instance)
    return tmp


def same_distribution(a: Sequence, b: Sequence, alpha: float) -> float:
    """p-value of a chi-square test that two samples of hashable values share a law."""
    ca, cb = Counter(a), Counter(b)
    keys = sorted(set(ca) | set(cb), key=repr)
    if len(keys) == 1:
        return 1.0
    table = np.array([[ca[k] for k in keys], [cb[k] for k in keys]])
    return float(chi2_contingency(table)[1])


def compare_steps(
    sample_a: Callable[[], tuple],
    sample_b: Callable[[], tuple],
    n: int,
    state_keys: Sequence,
    n_obs: int,
    alpha: float = 1e-3,
) -> list[str]:
    """Draw ``n`` steps from each sampler; test every next-state fluent, every observation
    fluent and the reward (marginals), Bonferroni-corrected. Returns the failures."""
    ra = [sample_a() for _ in range(n)]
    rb = [sample_b() for _ in range(n)]
    tests: list[tuple[str, list, list]] = []
    for k in state_keys:
        tests.append((f"next {k}", [int(x[0][k]) for x in ra], [int(x[0][k]) for x in rb]))
    for i in range(n_obs):
        tests.append((f"obs {i}", [x[1][i] for x in ra], [x[1][i] for x in rb]))
    tests.append(("reward", [round(x[2], 9) for x in ra], [round(x[2], 9) for x in rb]))
    tests.append(("done", [x[3] for x in ra], [x[3] for x in rb]))
    bad = []
    for name, xa, xb in tests:
        p = same_distribution(xa, xb, alpha)
        if p < alpha / len(tests):
            bad.append(
                f"{name}: p={p:.2g} ({Counter(xa).most_common(3)} vs {Counter(xb).most_common(3)})"
            )
    return bad


#: a goal-less RDDL POMDP (one file, domain and instance) that ends at its horizon of 3
GOAL_LESS = """
domain coin {
  pvariables {
    heads : { state-fluent, bool, default = false };
    flip : { action-fluent, bool, default = false };
    seen : { observ-fluent, bool };
  };
  cpfs {
    heads' = if (flip) then Bernoulli(0.5) else heads;
    seen = heads';
  };
  reward = if (heads) then 1 else 0;
}
non-fluents nf_coin { domain = coin; }
instance coin1 {
  domain = coin;
  non-fluents = nf_coin;
  max-nondef-actions = 1;
  horizon = 3;
  discount = 1.0;
}
"""
