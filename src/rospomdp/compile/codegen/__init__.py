"""Model -> Python source text of numba functions ``step``, ``legal`` and ``init``.

Files: ``module`` assembles the module text (``generate``); ``step``, ``legal`` and
``initstate`` build the three functions' bodies; ``expr`` emits expressions (``ExprEmitter``),
``aggregates`` the aggregates (dense, sparse over constant guards, bit masks), ``exprtypes``
types them, ``tables`` holds the module's constant arrays, ``emit`` the line blocks, literals,
casts and operator tables; ``obscoding`` defines observation ids; ``version`` the generator's
hash in every cache key (every file of this package is hashed).

Observation ids are mixed radix over the fluents the action observes (``ActionDef.observes``;
all observation fluents when None), or a 63-bit hash when that would not fit (``ObsCoding``).
Aggregates whose body has a part known at generation time (a non-fluent guard) iterate only
the tuples where it holds (``aggregates.try_sparse``).

Bernoulli loops (every instance of a bool fluent whose CPF is one draw with deterministic
``p``: state CPFs, one-parameter observation CPFs) take 32-bit draws, two per SplitMix64
output (``rng.u32_at``, ``bern_threshold32``), in both forms. The fast form (``fast=True``,
the default; ``fast=False`` is the plain reference for tests) writes state Bernoulli loops in
two passes (thresholds into ``out``, then one branch-free, vectorisable pass taking instances
``k`` and ``k + n // 2`` from output ``k``), takes observation Bernoulli loops the same way
with digits added at place values (no loop-carried chain), counts small bool fluents over
constant sets as ``popcount`` of bit masks (``try_bitmask``), multiplies by reciprocal tables
instead of dividing by never-zero constants, computes short safe ``if`` arms both and
``select``s, and compiles ``step`` with ``fastmath={'reassoc', 'nsz'}`` (sums vectorise). Both
forms draw the same numbers: results agree step for step, floats up to that rounding.
"""

from rospomdp.compile.codegen.module import generate
from rospomdp.compile.codegen.obscoding import ObsCoding, obs_coding, obs_hash
from rospomdp.compile.codegen.version import GENERATOR_VERSION, generator_hash

__all__ = ["GENERATOR_VERSION", "ObsCoding", "generate", "generator_hash", "obs_coding", "obs_hash"]
