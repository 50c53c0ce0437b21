"""The benchmark domains (RockSample(n, k) and Tag) as RDDL text, and the instance writers.

The definitions follow the field's reference implementations, which produced the published
figures (DESPOT's ``rock_sample.cpp`` / ``base_tag.cpp``, the same as Silver & Veness's POMCP
code); ``benchmarks/domains/README.md`` states every convention. Run this file to regenerate the
committed files under ``benchmarks/domains/`` (a test checks they are up to date)::

    .venv/bin/python benchmarks/quality_lib/domains.py

Coordinates: ``x`` is the column (east = x + 1), ``y`` the row (north = y + 1), both from 0.
What plain RDDL cannot say is written as rospomdp pragmas (``//@`` comments, which pyRDDLGym
skips; ``rospomdp.io.rddl.pragmas``): the random initial state (``//@ bernoulli``,
``//@ choice``) and the ranges of the int fluents (``//@ bounds``).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DISCOUNT = 0.95
#: Episode cap in steps. gamma**100 = 0.006: whatever happens later is worth < 0.1 in
#: RockSample (one +10 exit) and < 0.12 in Tag (-1 per step forever); DESPOT simulates 90.
HORIZON = 100
HALF_EFFICIENCY_DISTANCE = 20.0
GOOD_PROB = 0.5

DOMAINS_DIR = Path(__file__).resolve().parent.parent / "domains"

Cell = tuple[int, int]


# ---------------------------------------------------------------------------------------------
# RockSample(n, k)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RockSampleSpec:
    """A RockSample layout: grid size, robot start and rock cells (rock i = ``rocks[i]``)."""

    n: int
    start: Cell
    rocks: tuple[Cell, ...]

    @property
    def k(self) -> int:
        return len(self.rocks)

    @property
    def name(self) -> str:
        return f"rocksample_{self.n}_{self.k}"

    def check_accuracy(self, rock: int, pos: Cell) -> float:
        """P(check_rock reports the true quality) from ``pos``: (1 + 2^(-d/20)) / 2."""
        rx, ry = self.rocks[rock]
        d = math.hypot(pos[0] - rx, pos[1] - ry)
        return 0.5 * (1.0 + 2.0 ** (-d / HALF_EFFICIENCY_DISTANCE))


ROCKSAMPLE_7_8 = RockSampleSpec(
    7, (0, 3), ((2, 0), (0, 1), (3, 1), (6, 3), (2, 4), (3, 4), (5, 5), (1, 6))
)
ROCKSAMPLE_11_11 = RockSampleSpec(
    11,
    (0, 5),
    ((0, 3), (0, 7), (1, 8), (2, 4), (3, 3), (3, 8), (4, 3), (5, 8), (6, 1), (9, 3), (9, 9)),
)


def rocksample_random_layout(n: int, k: int, seed: int) -> RockSampleSpec:
    """RockSample(n, k) with k rocks at distinct cells drawn from ``seed``; start (0, n // 2).

    As DESPOT's ``InitGeneral``: any cell may hold a rock, the start cell included.
    """
    if k > n * n:
        raise ValueError(f"RockSample({n}, {k}): {k} rocks do not fit on {n * n} cells")
    rng = np.random.default_rng(np.random.SeedSequence([0x5EED_0C5, n, k, int(seed)]))
    cells = rng.choice(n * n, size=k, replace=False)
    rocks = tuple((int(c) % n, int(c) // n) for c in cells)
    return RockSampleSpec(n, (0, n // 2), rocks)


def rocksample_15_15(seed: int) -> RockSampleSpec:
    """The RockSample(15, 15) layout of the episode with this seed."""
    return rocksample_random_layout(15, 15, seed)


def _rock_here(xv: str = "x", yv: str = "y") -> str:
    return f"(({xv} == ROCK_X(?r)) ^ ({yv} == ROCK_Y(?r)))"


#: The "legal" variant's preconditions: the -100 actions (a move off the grid other than east,
#: sample off a rock) become invalid actions. rospomdp's invalid-action rule with penalty -100
#: keeps the state and pays -100, as the standard domain does, so dynamics and rewards are the
#: same and only the observation differs ("invalid"). The planner then sees, from the model
#: alone, that these actions are not available: its random-legal rollouts and tree skip them,
#: as POMCP's own RockSample code does by generating only legal actions.
_LEGAL_PRECONDITIONS = """
        north => (y < SIZE - 1);
        south => (y > 0);
        west => (x > 0);
        sample => (exists_{?r : rock} [(x == ROCK_X(?r)) ^ (y == ROCK_Y(?r))]);"""


def rocksample_domain(legal: bool = False) -> str:
    """The RockSample domain (one text for every n, k; the layout is in the non-fluents).

    ``legal=True`` writes the equivalent "legal" variant (see ``_LEGAL_PRECONDITIONS``)."""
    pre = _LEGAL_PRECONDITIONS if legal else ""
    pragma = (
        "// rospomdp pragma: an invalid action keeps the state and pays -100, as the standard\n"
        "// domain does for these moves (pyRDDLGym does not enforce the preconditions)\n"
        "//@ invalid-penalty = -100;\n"
        if legal
        else ""
    )
    name = "rock_sample_legal" if legal else "rock_sample"
    dist = "sqrt[(x' - ROCK_X(?r)) * (x' - ROCK_X(?r)) + (y' - ROCK_Y(?r)) * (y' - ROCK_Y(?r))]"
    acc = f"(0.5 * (1.0 + pow[2.0, -{dist} / HALF_EFFICIENCY_DISTANCE]))"
    return f"""\
// RockSample(n, k) (Smith & Simmons 2004), as in the POMCP and DESPOT papers' experiments.
// Generated by benchmarks/quality_lib/domains.py; conventions in benchmarks/domains/README.md.
// x = column (east = x + 1), y = row (north = y + 1), 0 <= x, y < SIZE.
// Moving east from x = SIZE - 1 exits (+10, episode ends); bumping into another edge: stay,
// -100. sample: +10 on a good rock, -10 on a bad one (the rock becomes bad), -100 elsewhere.
// check(?r): reading_good is the rock's true quality w.p. (1 + 2^(-d / 20)) / 2, d the
// Euclidean distance to the rock; it is false after every other action.
{pragma}domain {name} {{

    requirements = {{ partially-observed }};

    types {{
        rock : object;
    }};

    pvariables {{
        SIZE : {{ non-fluent, int, default = 7 }};
        ROCK_X(rock) : {{ non-fluent, int, default = 0 }};
        ROCK_Y(rock) : {{ non-fluent, int, default = 0 }};
        HALF_EFFICIENCY_DISTANCE : {{ non-fluent, real, default = {HALF_EFFICIENCY_DISTANCE} }};

        x : {{ state-fluent, int, default = 0 }};
        y : {{ state-fluent, int, default = 0 }};
        good(rock) : {{ state-fluent, bool, default = false }};
        exited : {{ state-fluent, bool, default = false }};

        north : {{ action-fluent, bool, default = false }};
        south : {{ action-fluent, bool, default = false }};
        east : {{ action-fluent, bool, default = false }};
        west : {{ action-fluent, bool, default = false }};
        sample : {{ action-fluent, bool, default = false }};
        check(rock) : {{ action-fluent, bool, default = false }};

        reading_good : {{ observ-fluent, bool }};
    }};

    cpfs {{
        x' = if (east ^ (x < SIZE - 1)) then x + 1
             else if (west ^ (x > 0)) then x - 1
             else x;
        y' = if (north ^ (y < SIZE - 1)) then y + 1
             else if (south ^ (y > 0)) then y - 1
             else y;
        exited' = exited | (east ^ (x == SIZE - 1));
        good'(?r) = good(?r) ^ ~(sample ^ {_rock_here()});

        // at most one check(?r) is true: the sum is that rock's P(reading_good), else 0
        reading_good = Bernoulli(sum_{{?r : rock}} [
            check(?r) * (if (good'(?r)) then {acc} else 1.0 - {acc})
        ]);
    }};

    reward = (if (north ^ (y == SIZE - 1)) then -100 else 0)
           + (if (south ^ (y == 0)) then -100 else 0)
           + (if (west ^ (x == 0)) then -100 else 0)
           + (if (east ^ (x == SIZE - 1)) then 10 else 0)
           + (if (sample ^ ~(exists_{{?r : rock}} [{_rock_here()}])) then -100 else 0)
           + (if (sample) then sum_{{?r : rock}} [
                 {_rock_here()} * (if (good(?r)) then 10 else -10)
             ] else 0);

    // exactly one action per step: the no-op (no action fluent true) is not a RockSample move
    action-preconditions {{
        north + south + east + west + sample + (sum_{{?r : rock}} [check(?r)]) == 1;{pre}
    }};

    termination {{
        exited;
    }};

    state-invariants {{
        (x >= 0) ^ (x < SIZE);
        (y >= 0) ^ (y < SIZE);
    }};
}}
"""


def _rock_objects(spec: RockSampleSpec) -> str:
    return ", ".join(f"r{i}" for i in range(spec.k))


def rocksample_instance(
    spec: RockSampleSpec,
    good: Sequence[bool] | None = None,
    start: Cell | None = None,
    horizon: int = HORIZON,
    name: str | None = None,
    legal: bool = False,
) -> str:
    """Non-fluents + instance for ``spec``. By default the initial belief is the prior (each
    rock good w.p. 0.5, ``//@ bernoulli``); ``good`` fixes the rock qualities and ``start`` the
    robot's cell (for tests and for a known world). ``legal``: for the legal variant."""
    name = name or (spec.name + ("_legal" if legal else ""))
    x0, y0 = start or spec.start
    nf = [f"SIZE = {spec.n};"]
    for i, (rx, ry) in enumerate(spec.rocks):
        nf.append(f"ROCK_X(r{i}) = {rx};")
        nf.append(f"ROCK_Y(r{i}) = {ry};")
    init = [f"x = {x0};", f"y = {y0};"]
    pragmas = [f"bounds x = 0 .. {spec.n - 1};", f"bounds y = 0 .. {spec.n - 1};"]
    if good is not None:
        if len(good) != spec.k:
            raise ValueError(f"{spec.name}: {len(good)} rock qualities given, {spec.k} expected")
        init += [f"good(r{i}) = true;" for i, g in enumerate(good) if g]
    else:
        pragmas += [f"bernoulli {GOOD_PROB} : good(r{i});" for i in range(spec.k)]
    return _instance_text(
        "rock_sample_legal" if legal else "rock_sample",
        name,
        f"rock : {{{_rock_objects(spec)}}};",
        nf,
        init,
        horizon,
        pragmas,
    )


def write_rocksample(
    spec: RockSampleSpec, out_dir: str | Path, horizon: int = HORIZON, legal: bool = False
) -> Path:
    """Write ``domain.rddl`` and ``instance.rddl`` for ``spec`` into ``out_dir``."""
    return write_model(
        Path(out_dir),
        rocksample_domain(legal),
        rocksample_instance(spec, horizon=horizon, legal=legal),
    )


# ---------------------------------------------------------------------------------------------
# Tag (Pineau, Gordon & Thrun 2003)
# ---------------------------------------------------------------------------------------------

TAG_WIDTH = 10
TAG_STRIP_ROWS = 2
TAG_COLUMN_X = (5, 7)
TAG_HEIGHT = 5
#: The 29 free cells: the strip x 0-9, y 0-1, then the column x 5-7, y 2-4 (cell index order).
TAG_CELLS: tuple[Cell, ...] = tuple(
    [(x, y) for y in range(TAG_STRIP_ROWS) for x in range(TAG_WIDTH)]
    + [
        (x, y)
        for y in range(TAG_STRIP_ROWS, TAG_HEIGHT)
        for x in range(TAG_COLUMN_X[0], TAG_COLUMN_X[1] + 1)
    ]
)
TAG_MOVE_AWAY = 0.8


def tag_inside(cell: Cell) -> bool:
    """Whether ``cell`` is one of the 29 free cells."""
    return cell in _TAG_CELL_SET


_TAG_CELL_SET = frozenset(TAG_CELLS)


def tag_opponent_distribution(robot: Cell, opponent: Cell) -> dict[Cell, float]:
    """The opponent's next-cell distribution (Pineau et al. 2003, as DESPOT's ``base_tag.cpp``).

    x and y are treated separately, each with probability 0.4: if the opponent's x differs from
    the robot's it steps away along x (0.4), else east or west (0.2 each); likewise along y. It
    stays with 0.2. A step into a wall or off the map leaves it in place. ``robot`` is the
    robot's cell *before* its own move (both move at once).
    """
    dist: dict[Cell, float] = {}

    def add(dx: int, dy: int, p: float) -> None:
        target = (opponent[0] + dx, opponent[1] + dy)
        cell = target if tag_inside(target) else opponent
        dist[cell] = dist.get(cell, 0.0) + p

    half = TAG_MOVE_AWAY / 2
    if opponent[0] == robot[0]:
        add(1, 0, half / 2)
        add(-1, 0, half / 2)
    else:
        add(1 if opponent[0] > robot[0] else -1, 0, half)
    if opponent[1] == robot[1]:
        add(0, 1, half / 2)
        add(0, -1, half / 2)
    else:
        add(0, 1 if opponent[1] > robot[1] else -1, half)
    add(0, 0, 1.0 - TAG_MOVE_AWAY)
    return dist


def _inside(cx: str, cy: str) -> str:
    return (
        f"(({cx} >= 0) ^ ({cx} < WIDTH) ^ ({cy} >= 0) ^ (({cy} < STRIP_ROWS) | "
        f"(({cx} >= COLUMN_X_MIN) ^ ({cx} <= COLUMN_X_MAX) ^ ({cy} < HEIGHT))))"
    )


def tag_domain() -> str:
    """The Tag domain."""
    half = TAG_MOVE_AWAY / 2
    quarter = TAG_MOVE_AWAY / 4
    stay = round(1.0 - TAG_MOVE_AWAY, 12)
    return f"""\
// Tag (Pineau, Gordon & Thrun 2003), as in the POMCP and DESPOT papers' experiments.
// Generated by benchmarks/quality_lib/domains.py; conventions in benchmarks/domains/README.md.
// Free cells: x 0-9 on rows y 0-1, plus x 5-7 on rows y 2-4 (29 cells). north = y + 1.
// Every move costs -1; tag pays +10 and ends the episode when the robot is on the opponent's
// cell, else -10. The robot moves deterministically (a move into a wall stays). At the same
// time the opponent moves away from the robot's current cell w.p. 0.8 and stays otherwise:
// along x, 0.4 away (0.2 east + 0.2 west when the x are equal); along y the same; a move into
// a wall stays. The robot observes its own cell and whether the opponent is on it.
domain tag {{

    requirements = {{ partially-observed }};

    types {{
        direction : {{ @to_east, @to_west, @to_north, @to_south, @to_stay }};
    }};

    pvariables {{
        WIDTH : {{ non-fluent, int, default = {TAG_WIDTH} }};
        STRIP_ROWS : {{ non-fluent, int, default = {TAG_STRIP_ROWS} }};
        COLUMN_X_MIN : {{ non-fluent, int, default = {TAG_COLUMN_X[0]} }};
        COLUMN_X_MAX : {{ non-fluent, int, default = {TAG_COLUMN_X[1]} }};
        HEIGHT : {{ non-fluent, int, default = {TAG_HEIGHT} }};

        rx : {{ state-fluent, int, default = 0 }};
        ry : {{ state-fluent, int, default = 0 }};
        ox : {{ state-fluent, int, default = 0 }};
        oy : {{ state-fluent, int, default = 0 }};
        tagged : {{ state-fluent, bool, default = false }};

        opponent_move : {{ interm-fluent, direction }};

        north : {{ action-fluent, bool, default = false }};
        south : {{ action-fluent, bool, default = false }};
        east : {{ action-fluent, bool, default = false }};
        west : {{ action-fluent, bool, default = false }};
        tag : {{ action-fluent, bool, default = false }};

        seen_x : {{ observ-fluent, int }};
        seen_y : {{ observ-fluent, int }};
        seen_opponent : {{ observ-fluent, bool }};
    }};

    cpfs {{
        opponent_move = Discrete(direction,
            @to_east : if (ox > rx) then {half} else if (ox == rx) then {quarter} else 0.0,
            @to_west : if (ox < rx) then {half} else if (ox == rx) then {quarter} else 0.0,
            @to_north : if (oy > ry) then {half} else if (oy == ry) then {quarter} else 0.0,
            @to_south : if (oy < ry) then {half} else if (oy == ry) then {quarter} else 0.0,
            @to_stay : {stay}
        );

        rx' = if (east ^ {_inside("rx + 1", "ry")}) then rx + 1
              else if (west ^ {_inside("rx - 1", "ry")}) then rx - 1
              else rx;
        ry' = if (north ^ {_inside("rx", "ry + 1")}) then ry + 1
              else if (south ^ {_inside("rx", "ry - 1")}) then ry - 1
              else ry;
        ox' = if ((opponent_move == @to_east) ^ {_inside("ox + 1", "oy")}) then ox + 1
              else if ((opponent_move == @to_west) ^ {_inside("ox - 1", "oy")}) then ox - 1
              else ox;
        oy' = if ((opponent_move == @to_north) ^ {_inside("ox", "oy + 1")}) then oy + 1
              else if ((opponent_move == @to_south) ^ {_inside("ox", "oy - 1")}) then oy - 1
              else oy;
        tagged' = tagged | (tag ^ (rx == ox) ^ (ry == oy));

        seen_x = rx';
        seen_y = ry';
        seen_opponent = (rx' == ox') ^ (ry' == oy');
    }};

    reward = if (tag) then (if ((rx == ox) ^ (ry == oy)) then 10 else -10) else -1;

    // exactly one action per step: the no-op (no action fluent true) is not a Tag move
    action-preconditions {{
        north + south + east + west + tag == 1;
    }};

    termination {{
        tagged;
    }};

    state-invariants {{
        {_inside("rx", "ry")};
        {_inside("ox", "oy")};
    }};
}}
"""


def tag_instance(
    robot: Cell | None = None,
    opponent: Cell | None = None,
    horizon: int = HORIZON,
    name: str = "tag",
) -> str:
    """The Tag instance. By default robot and opponent are each uniform over the 29 cells
    (two ``//@ choice`` pragmas); ``robot``/``opponent`` fix a start cell instead (tests)."""
    init: list[str] = []
    pragmas = [f"bounds {f} = 0 .. {TAG_WIDTH - 1};" for f in ("rx", "ox", "seen_x")]
    pragmas += [f"bounds {f} = 0 .. {TAG_HEIGHT - 1};" for f in ("ry", "oy", "seen_y")]
    w = repr(1.0 / len(TAG_CELLS))
    for (fx, fy), cell, who in (
        (("rx", "ry"), robot, "robot"),
        (("ox", "oy"), opponent, "opponent"),
    ):
        if cell is not None:
            if not tag_inside(cell):
                raise ValueError(f"Tag: {cell} is not a free cell")
            init += [f"{fx} = {cell[0]};", f"{fy} = {cell[1]};"]
        else:
            options = [f'  {w} "{who} ({x},{y})" : {fx} = {x}, {fy} = {y};' for x, y in TAG_CELLS]
            pragmas += ["choice {"] + options + ["};"]
    return _instance_text("tag", name, None, [], init, horizon, pragmas)


def write_tag(out_dir: str | Path) -> Path:
    """Write ``domain.rddl`` and ``instance.rddl`` for Tag into ``out_dir``."""
    return write_model(Path(out_dir), tag_domain(), tag_instance())


# ---------------------------------------------------------------------------------------------
# shared
# ---------------------------------------------------------------------------------------------


def _instance_text(
    domain: str,
    name: str,
    objects: str | None,
    nonfluents: list[str],
    init: list[str],
    horizon: int,
    pragmas: Sequence[str] = (),
) -> str:
    lines = [
        "// Generated by benchmarks/quality_lib/domains.py.",
        "// rospomdp pragmas (pyRDDLGym skips them): int ranges and the initial belief.",
        *[f"//@ {p}" for p in pragmas],
        f"non-fluents {name}_nf {{",
        f"    domain = {domain};",
    ]
    if objects:
        lines += ["    objects {", f"        {objects}", "    };"]
    if nonfluents:
        lines += ["    non-fluents {"] + [f"        {t}" for t in nonfluents] + ["    };"]
    lines += [
        "}",
        "",
        f"instance {name} {{",
        f"    domain = {domain};",
        f"    non-fluents = {name}_nf;",
    ]
    if init:
        lines += ["    init-state {"] + [f"        {t}" for t in init] + ["    };"]
    lines += [
        "    max-nondef-actions = 1;",
        f"    horizon = {horizon};",
        f"    discount = {DISCOUNT};",
        "}",
        "",
    ]
    return "\n".join(lines)


def write_model(out: Path, domain: str, instance: str) -> Path:
    """Write a domain + instance into folder ``out`` (files are rewritten only if changed)."""
    out.mkdir(parents=True, exist_ok=True)
    for path, text in ((out / "domain.rddl", domain), (out / "instance.rddl", instance)):
        if not path.exists() or path.read_text() != text:
            path.write_text(text)
    return out


def committed_models() -> dict[str, Path]:
    """The model folders committed under ``benchmarks/domains/`` (RockSample(15, 15) is made
    per episode by ``write_rocksample(rocksample_15_15(seed), dir)``)."""
    return {
        "rocksample_7_8": DOMAINS_DIR / "rocksample_7_8",
        "rocksample_11_11": DOMAINS_DIR / "rocksample_11_11",
        "tag": DOMAINS_DIR / "tag",
    }


def write_committed(root: Path = DOMAINS_DIR) -> list[Path]:
    """(Re)write every committed model folder under ``root``."""
    return [
        write_rocksample(ROCKSAMPLE_7_8, root / "rocksample_7_8"),
        write_rocksample(ROCKSAMPLE_11_11, root / "rocksample_11_11"),
        write_tag(root / "tag"),
    ]


if __name__ == "__main__":
    for p in write_committed(Path(sys.argv[1]) if len(sys.argv) > 1 else DOMAINS_DIR):
        print(p)
