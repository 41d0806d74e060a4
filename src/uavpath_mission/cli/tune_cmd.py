"""``uavpath-mission tune SCENARIO``: the paper's greedy choice of population, iterations and points.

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

import argparse
import json
import math
import re
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ..errors import InputError, UavpathError
from ..files import write_atomic
from ..planning.optimum import Reference
from ..planning.problem import PlanningProblem
from ..planning.registry import PLANNER_CLASSES
from ..planning.run import plan
from ..safety.validator import PathLimits, validate_path
from ..scenario.load import load_scenario, parse_scenario
from ..scenario.model import PlannerConfig, Scenario
from .args import positive_int
from .exit_codes import ExitCode
from .progress import ProgressBar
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


# ---------------------------------------------------------------------------------------------
# Writing the tuned [planner] table back into a copy of the scenario
# ---------------------------------------------------------------------------------------------

_PLANNER_HEADER = re.compile(r"^\s*\[\s*planner\s*\]\s*(#.*)?$")
_ANY_HEADER = re.compile(r"^\s*\[")


def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string
    return repr(v)


def planner_table(cfg: PlannerConfig, note: str) -> str:
    lines = [f"[planner]  # {note}"]
    lines += [f"{k} = {_toml_value(getattr(cfg, k))}" for k in PlannerConfig.__dataclass_fields__]
    return "\n".join(lines) + "\n"


def with_planner(text: str, cfg: PlannerConfig, note: str) -> str:
    """``text`` with its ``[planner]`` table replaced by ``cfg`` (appended when there is none)."""
    lines = text.splitlines(keepends=True)
    table = planner_table(cfg, note)
    head = next((i for i, line in enumerate(lines) if _PLANNER_HEADER.match(line)), None)
    if head is None:
        sep = "" if not text or text.endswith("\n") else "\n"
        return text + sep + "\n" + table
    end = next((i for i in range(head + 1, len(lines)) if _ANY_HEADER.match(lines[i])), len(lines))
    # Comments and blank lines just above the next table belong to it.
    while end > head + 1 and (not lines[end - 1].strip() or lines[end - 1].lstrip().startswith("#")):
        end -= 1
    rest = "".join(lines[end:])
    return "".join(lines[:head]) + table + ("\n" if rest and not rest.startswith("\n") else "") + rest


def write_tuned(scenario: Scenario, cfg: PlannerConfig, target: Path, note: str) -> None:
    try:
        text = Path(scenario.source).read_text(encoding="utf-8")
    except OSError as exc:
        raise UavpathError(f"{scenario.source}: cannot read the file again: {exc.strerror or exc}") from None
    new = with_planner(text, cfg, note)
    check = parse_scenario(new, str(target), default_name=target.stem)
    if check.planner != cfg:
        raise UavpathError(f"--write {target}: could not replace the [planner] table of {scenario.source}")
    try:
        write_atomic(target, new)
    except OSError as exc:
        raise UavpathError(f"--write {target}: {exc.strerror or exc}") from None


# ---------------------------------------------------------------------------------------------
# The command
# ---------------------------------------------------------------------------------------------


def _grid(parameter: str):
    lo, hi = GRID_MINIMUM[parameter], GRID_MAXIMUM[parameter]

    def parse(text: str) -> tuple[int, ...]:
        values = []
        for part in text.split(","):
            part = part.strip()
            try:
                v = int(part)
            except ValueError:
                raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
            if not lo <= v <= hi:
                raise argparse.ArgumentTypeError(f"values must be in [{lo}, {hi}], got {v}")
            values.append(v)
        return tuple(sorted(set(values)))

    return parse


def _percent(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v >= 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return v


def add_parser(sub) -> None:
    p = sub.add_parser("tune", help="choose population, iterations and waypoints greedily (paper)")
    p.add_argument("scenario", help="scenario file (missions/*.toml)")
    p.add_argument("--algorithm", choices=TUNABLE, help="planner (default: the scenario's)")
    p.add_argument("--seeds", type=positive_int(1), default=DEFAULT_SEEDS, metavar="N",
                   help=f"score each candidate by the median over seeds 1..N (default {DEFAULT_SEEDS})")
    for parameter, flag in (("population", "--population-grid"), ("iterations", "--iterations-grid"),
                            ("max_waypoints", "--waypoints-grid")):
        p.add_argument(flag, type=_grid(parameter), dest=f"grid_{parameter}", metavar="A,B,...",
                       help=f"values to try (default {','.join(map(str, DEFAULT_GRID[parameter]))})")
    p.add_argument("--budget", type=positive_int(1), metavar="EVALS",
                   help="equal nominal budget: iterations = EVALS / population - 1 (not swept)")
    p.add_argument("--rounds", type=positive_int(1), default=MAX_ROUNDS, help=f"at most (default {MAX_ROUNDS})")
    p.add_argument("--tolerance", type=_percent, default=DEFAULT_TOLERANCE_PCT, metavar="PCT",
                   help=f"a change must lower the median by more than PCT %% (default {DEFAULT_TOLERANCE_PCT})")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--write", type=Path, metavar="FILE",
                   help="write a copy of the scenario with the tuned [planner] table (.toml)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> ExitCode:
    scenario = load_scenario(args.scenario)
    algorithm = args.algorithm or scenario.planner.algorithm
    if algorithm not in TUNABLE:
        raise InputError(f"{scenario.source}: planner.algorithm: {algorithm} has no population, iterations "
                         f"or waypoints to tune; use --algorithm {'/'.join(TUNABLE)}")
    if args.write is not None and args.write.suffix.lower() != ".toml":
        raise InputError(f"--write {args.write}: the file must end in .toml")
    grid = {p: getattr(args, f"grid_{p}") or DEFAULT_GRID[p] for p in PARAMETERS}
    if args.budget is not None:
        check_budget(args.budget, (*grid["population"], scenario.planner.population))
    study = Study.of(scenario)
    seeds = list(range(1, args.seeds + 1))

    swept = len(PARAMETERS) - (args.budget is not None)
    upper = args.rounds * sum(len(grid[p]) + 1 for p in PARAMETERS) * len(seeds) if swept else 1
    bar = ProgressBar(stderr, f"tune {algorithm} {scenario.name}")
    best = [math.inf]

    def on_run(done: int, cost: float) -> None:
        best[0] = min(best[0], cost)
        bar(done, max(upper, done), best[0])

    started = time.perf_counter()
    try:
        t = tune(study, algorithm, Candidate.of(scenario.planner), seeds, grid, budget=args.budget,
                 rounds=args.rounds, tolerance_pct=args.tolerance, on_run=on_run)
    finally:
        bar.close()
    runtime_s = time.perf_counter() - started

    files: list[str] = []
    if args.write is not None:
        c = t.chosen.candidate
        cfg = replace(scenario.planner, algorithm=algorithm, population=c.population, iterations=c.iterations,
                      max_waypoints=c.max_waypoints)
        note = (f"tuned by `uavpath-mission tune` ({algorithm}, median of seeds 1..{len(seeds)}: "
                f"{_fmt(t.start.median)} -> {_fmt(t.chosen.median)})")
        write_tuned(scenario, cfg, args.write, note)
        files.append(str(args.write))

    summary = tuning_summary(scenario, study.reference, t, runtime_s, files)
    stdout.write(json.dumps(summary) + "\n" if args.json else _table(summary))
    return ExitCode.OK


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None  # JSON has no infinity


def _gap_pct(cost: float, reference_m: float) -> float:
    return (cost / reference_m - 1.0) * 100.0


def _fmt(x: float | None, spec: str = ".3f") -> str:
    return "inf" if x is None or not math.isfinite(x) else format(x, spec)


def tuning_summary(scenario: Scenario, reference: Reference, t: Tuning, runtime_s: float,
                   files: list[str]) -> dict[str, Any]:
    ref = reference.length_m

    def point(s: Score) -> dict[str, Any]:
        return {**s.candidate.as_dict(), "median_cost": _num(s.median), "gap_pct": _num(_gap_pct(s.median, ref)),
                "valid_rate": s.valid_rate, "median_evaluations": s.median_evaluations}

    return {
        "scenario": scenario.name,
        "algorithm": t.algorithm,
        "seeds": list(t.seeds),
        "reference": {"length_m": ref, "method": reference.method, "exact": reference.exact},
        "grid": {p: list(v) for p, v in t.grid.items()},
        "budget": t.budget,
        "tolerance_pct": t.tolerance_pct,
        "start": point(t.start),
        "chosen": point(t.chosen),
        "gain": _num(t.gain),
        "rounds": t.rounds,
        "steps": [{"step": s.step, "round": s.round, "parameter": s.parameter, "from": s.old, "to": s.new,
                   "before": _num(s.before_median), "after": _num(s.after_median), "gain": _num(s.gain),
                   "gap_pct": _num(_gap_pct(s.after_median, ref))} for s in t.steps],
        "candidates": [point(s) | {"costs": [_num(c) for c in s.costs]} for s in t.scores],
        "runs": t.runs,
        "runtime_s": round(runtime_s, 3),
        "files": files,
    }


def _table(s: dict[str, Any]) -> str:
    ref = s["reference"]
    budget = f", budget {s['budget']} evaluations" if s["budget"] is not None else ""
    lines = [f"{s['scenario']}, {s['algorithm']}: median validated cost over seeds 1..{len(s['seeds'])}{budget}; "
             f"reference {ref['length_m']:.3f} m ({'exact' if ref['exact'] else 'upper bound'})",
             f"{'step':>4} {'round':>5}  {'parameter':13} {'from -> to':>12} {'before':>9} {'after':>9} "
             f"{'gain':>8} {'gap':>8}"]
    for st in s["steps"]:
        move = f"{st['from']} -> {st['to']}" if st["from"] != st["to"] else f"{st['from']} (kept)"
        gap = "inf" if st["gap_pct"] is None else f"{st['gap_pct']:.2f}%"
        lines.append(f"{st['step']:>4} {st['round']:>5}  {st['parameter']:13} {move:>12} {_fmt(st['before']):>9} "
                     f"{_fmt(st['after']):>9} {_fmt(st['gain']):>8} {gap:>8}")
    for label in ("start", "chosen"):
        c = s[label]
        gap = "inf" if c["gap_pct"] is None else f"{c['gap_pct']:.2f}%"
        lines.append(f"{label + ':':8}population {c['population']}, iterations {c['iterations']}, "
                     f"max_waypoints {c['max_waypoints']}: median cost {_fmt(c['median_cost'])} (gap {gap}), "
                     f"valid {c['valid_rate']:.0%}, {c['median_evaluations']:.0f} evaluations")
    lines.append(f"{len(s['candidates'])} candidates, {s['runs']} runs in {s['runtime_s']:.1f} s")
    if s["files"]:
        lines.append(f"written {', '.join(s['files'])}")
    return "\n".join(lines) + "\n"
