"""The paper's greedy choice of population, iterations and points (used by ``tune`` and the paper study).

The seed paper obtains "optimal values for parameters such as population size, maximum number
of iterations, number of butterflies ... using greedy methods". We read that as a coordinate-wise
greedy search: start from the scenario's ``[planner]`` values, sweep one parameter over a small
grid while the others stay fixed, keep the best value, go on to the next parameter, and repeat
the round until nothing changes (at most ``MAX_ROUNDS`` rounds).

A candidate is scored by the median, over seeds 1..N, of its *validated* cost: the cost of the
path when the independent validator accepts it, +inf when it does not (so a candidate that fails
on more than half of the seeds scores +inf). A value replaces the current one only when it lowers
the median by more than ``tolerance`` per cent; among the values that do, the cheapest one
(fewest nominal evaluations, then the smallest value) within the tolerance of the best is taken.
Every change therefore gains more than the tolerance, and the chosen set never scores worse than
the start.

With ``--budget EVALS`` every candidate gets the same nominal number of cost evaluations,
``population x (iterations + 1)``: the iterations follow from the population and are not swept.
(BOA's throwing agent spends a few extra evaluations per iteration on top of that; the JSON
reports the evaluations actually spent.)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..errors import InputError
from ..planning.optimum import Reference
from ..planning.problem import PlanningProblem
from ..planning.registry import PLANNER_CLASSES
from ..planning.run import plan
from ..safety.validator import PathLimits, validate_path
from ..scenario.model import PlannerConfig, Scenario
from .study import limits_of, problem_of, reference_of

PARAMETERS = ("population", "iterations", "max_waypoints")
DEFAULT_GRID: dict[str, tuple[int, ...]] = {
    "population": (10, 20, 30, 50, 80),
    "iterations": (50, 100, 150, 200, 300),
    "max_waypoints": (2, 3, 4, 5, 6, 7, 8),
}
GRID_MINIMUM = {"population": 4, "iterations": 1, "max_waypoints": 1}  # as the scenario loader
GRID_MAXIMUM = {"population": 100_000, "iterations": 1_000_000, "max_waypoints": 200}
MAX_ROUNDS = 3
DEFAULT_SEEDS = 5
DEFAULT_TOLERANCE_PCT = 0.1
# Planners that have the three parameters (APF is deterministic and has none of them).
TUNABLE = tuple(name for name, cls in PLANNER_CLASSES.items() if cls.specs.stochastic)


# ---------------------------------------------------------------------------------------------
# The search, as a library (benchmarks/paper_study imports it)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Candidate:
    population: int
    iterations: int
    max_waypoints: int

    @property
    def nominal_evaluations(self) -> int:
        return self.population * (self.iterations + 1)

    def value(self, parameter: str) -> int:
        return getattr(self, parameter)

    def as_dict(self) -> dict[str, int]:
        return {p: self.value(p) for p in PARAMETERS}

    @classmethod
    def of(cls, cfg: PlannerConfig) -> Candidate:
        return cls(cfg.population, cfg.iterations, cfg.max_waypoints)


@dataclass(frozen=True)
class Study:
    """A scenario ready to be planned many times: problem, limits and reference, built once."""

    scenario: Scenario
    problem: PlanningProblem
    limits: PathLimits
    reference: Reference

    @classmethod
    def of(cls, scenario: Scenario) -> Study:
        return cls(scenario, problem_of(scenario, scenario.planner), limits_of(scenario), reference_of(scenario))


@dataclass(frozen=True)
class RunRecord:
    seed: int
    valid: bool
    cost: float  # the cost kernel's cost of the planned path
    length_m: float
    initial_cost: float  # best of the initial population: history[0]
    history: np.ndarray = field(repr=False)
    iterations: int
    evaluations: int
    runtime_s: float

    @property
    def validated_cost(self) -> float:
        return self.cost if self.valid else math.inf


def run_once(study: Study, algorithm: str, cand: Candidate, seed: int, **planner_kwargs: Any) -> RunRecord:
    """Plan once with ``cand`` and ``seed`` and validate the path independently."""
    s = study.scenario
    started = time.perf_counter()
    result = plan(study.problem, algorithm, seed=seed, iterations=cand.iterations, population=cand.population,
                  n_points=cand.max_waypoints, max_leg_m=s.vehicle.max_leg_m, **planner_kwargs)
    runtime_s = time.perf_counter() - started
    report = validate_path(result.path, s.world, study.limits, s.start, s.goal)
    history = np.asarray(result.history, float)
    return RunRecord(seed=seed, valid=bool(report.ok), cost=float(result.breakdown.cost),
                     length_m=float(report.length_m),
                     initial_cost=float(history[0]) if len(history) else math.nan,
                     history=history, iterations=int(result.iterations), evaluations=int(result.evaluations),
                     runtime_s=runtime_s)


@dataclass(frozen=True)
class Score:
    candidate: Candidate
    runs: tuple[RunRecord, ...]

    @property
    def costs(self) -> list[float]:
        return [r.validated_cost for r in self.runs]

    @property
    def median(self) -> float:
        return float(np.median(self.costs))

    @property
    def valid_rate(self) -> float:
        return float(np.mean([r.valid for r in self.runs]))

    @property
    def median_evaluations(self) -> float:
        return float(np.median([r.evaluations for r in self.runs]))


@dataclass(frozen=True)
class Step:
    step: int
    round: int
    parameter: str
    before: Candidate
    after: Candidate
    before_median: float
    after_median: float

    @property
    def old(self) -> int:
        return self.before.value(self.parameter)

    @property
    def new(self) -> int:
        return self.after.value(self.parameter)

    @property
    def gain(self) -> float:
        """How much the median validated cost fell (0 when the value stayed)."""
        if self.before == self.after:
            return 0.0
        return self.before_median - self.after_median


@dataclass(frozen=True)
class Tuning:
    algorithm: str
    seeds: tuple[int, ...]
    grid: dict[str, tuple[int, ...]]
    budget: int | None
    tolerance_pct: float
    start: Score
    chosen: Score
    steps: tuple[Step, ...]
    rounds: int
    scores: tuple[Score, ...]  # every candidate evaluated, in the order they were first run

    @property
    def gain(self) -> float:
        return self.start.median - self.chosen.median if self.start.candidate != self.chosen.candidate else 0.0

    @property
    def runs(self) -> int:
        return sum(len(s.runs) for s in self.scores)


def iterations_for_budget(budget: int, population: int) -> int:
    """Iterations that spend ``budget`` nominal evaluations: population x (iterations + 1)."""
    return budget // population - 1


def check_budget(budget: int, populations: Iterable[int]) -> None:
    worst = max(populations)
    if iterations_for_budget(budget, worst) < 1:
        raise InputError(f"--budget {budget}: too small for a population of {worst} "
                         f"(needs at least {2 * worst} evaluations)")


def tune(study: Study, algorithm: str, start: Candidate, seeds: Sequence[int],
         grid: dict[str, Sequence[int]] | None = None, *, budget: int | None = None, rounds: int = MAX_ROUNDS,
         tolerance_pct: float = DEFAULT_TOLERANCE_PCT,
         on_run: Callable[[int, float], None] | None = None) -> Tuning:
    """Coordinate-wise greedy search from ``start`` (see the module docstring).

    ``on_run(runs done, best validated cost of that run)`` is called after every planner run.
    """
    grid = {p: tuple(sorted(set(grid.get(p, DEFAULT_GRID[p]) if grid else DEFAULT_GRID[p]))) for p in PARAMETERS}
    seeds = tuple(seeds)
    if budget is not None:
        check_budget(budget, (*grid["population"], start.population))
        start = replace(start, iterations=iterations_for_budget(budget, start.population))
    swept = [p for p in PARAMETERS if not (budget is not None and p == "iterations")]
    cache: dict[Candidate, Score] = {}
    done = [0]

    def score(c: Candidate) -> Score:
        if c not in cache:
            records = []
            for seed in seeds:
                records.append(run_once(study, algorithm, c, seed))
                done[0] += 1
                if on_run is not None:
                    on_run(done[0], records[-1].validated_cost)
            cache[c] = Score(c, tuple(records))
        return cache[c]

    def variant(c: Candidate, parameter: str, value: int) -> Candidate:
        c = replace(c, **{parameter: value})
        if budget is not None and parameter == "population":
            c = replace(c, iterations=iterations_for_budget(budget, value))
        return c

    current = start
    steps: list[Step] = []
    rounds_run = 0
    for rnd in range(1, rounds + 1):
        rounds_run = rnd
        changed = False
        for parameter in swept:
            values = sorted(set(grid[parameter]) | {current.value(parameter)})
            candidates = [variant(current, parameter, v) for v in values]
            chosen = _pick(score(current), [score(c) for c in candidates], tolerance_pct, parameter)
            steps.append(Step(len(steps) + 1, rnd, parameter, current, chosen,
                              score(current).median, score(chosen).median))
            if chosen != current:
                current, changed = chosen, True
        if not changed:
            break
    return Tuning(algorithm, seeds, grid, budget, tolerance_pct, cache[start], cache[current], tuple(steps),
                  rounds_run, tuple(cache.values()))


def _pick(current: Score, scores: list[Score], tolerance_pct: float, parameter: str) -> Candidate:
    """The current candidate, unless one beats it by more than the tolerance (then the cheapest such)."""
    best = min(s.median for s in scores)
    if not math.isfinite(best):
        return current.candidate
    slack = abs(best) * tolerance_pct / 100.0
    cur = current.median
    better = [s for s in scores if s.median < cur and (not math.isfinite(cur) or cur - s.median > slack)]
    near = [s for s in better if s.median <= best + slack]
    if not near:
        return current.candidate
    return min(near, key=lambda s: (s.candidate.nominal_evaluations, s.candidate.value(parameter))).candidate
