"""Online planners behind one ``Planner`` interface, built by name with ``make_planner``.

``make_planner("pomcp", compiled, SolverConfig(...))`` gives POMCP (Silver & Veness 2010) over
the cached numba kernel in ``pomcp_kernel`` (its own settings are ``SolverConfig.pomcp``, a
``PomcpConfig``); ``"despot"`` gives AR-DESPOT (Ye et al. 2017, ``despot_kernel``; its settings
are ``SolverConfig.despot``, a ``DespotConfig``). The fields of ``SolverConfig`` itself are
shared by both, among them the risk bound ``max_invalid_risk`` (``risk``). Both take their model-derived
bounds from ``bounds``; other solvers register with ``register_planner``.
"""

from rospomdp.solvers.base import (
    CANDIDATES,
    MDP_LEAVES,
    ROLLOUTS,
    Budget,
    CompiledLike,
    DespotConfig,
    PlanInfo,
    Planner,
    PlanningError,
    PomcpConfig,
    SolverConfig,
    SolverConfigError,
    SolverError,
    available_planners,
    make_planner,
    register_planner,
)

TYPE_CHECKING = False
if TYPE_CHECKING:
    from rospomdp.solvers.despot import DESPOT
    from rospomdp.solvers.pomcp import POMCP


def __getattr__(name: str) -> object:
    """``POMCP`` and ``DESPOT`` load their numba kernels only when first asked for (PEP 562)."""
    if name == "POMCP":
        from rospomdp.solvers.pomcp import POMCP

        return POMCP
    if name == "DESPOT":
        from rospomdp.solvers.despot import DESPOT

        return DESPOT
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "CANDIDATES",
    "DESPOT",
    "MDP_LEAVES",
    "POMCP",
    "ROLLOUTS",
    "Budget",
    "CompiledLike",
    "DespotConfig",
    "PlanInfo",
    "Planner",
    "PlanningError",
    "PomcpConfig",
    "SolverConfig",
    "SolverConfigError",
    "SolverError",
    "available_planners",
    "make_planner",
    "register_planner",
]
