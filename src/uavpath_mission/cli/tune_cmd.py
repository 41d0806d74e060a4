"""``uavpath-mission tune SCENARIO``: run the greedy search of ``cli.tuning``, report it, and
optionally write a copy of the scenario with the tuned ``[planner]`` table.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, TextIO

from ..errors import InputError, UavpathError
from ..files import write_atomic
from ..planning.optimum import Reference
from ..scenario.load import load_scenario, parse_scenario
from ..scenario.model import PlannerConfig, Scenario
from .args import positive_int
from .exit_codes import ExitCode
from .progress import ProgressBar
from .tuning import (
    DEFAULT_GRID,
    DEFAULT_SEEDS,
    DEFAULT_TOLERANCE_PCT,
    GRID_MAXIMUM,
    GRID_MINIMUM,
    MAX_ROUNDS,
    PARAMETERS,
    TUNABLE,
    Candidate,
    Score,
    Study,
    Tuning,
    check_budget,
    tune,
)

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
