"""The pure half of ``uavpath-mission sweep``: the parameter grid, its tasks, one task's run, and the table.

A task is one (scenario, algorithm, seed, parameter set). :func:`run_task` runs it exactly as
``compare`` runs one seed (``plan``, then the independent validator), so the same task gives the
same row in any process, on any worker, in any order. Nothing here knows about Dask: the command
(``sweep_cmd``) ships scenarios and tasks to the workers and this module's functions run there.
"""

from __future__ import annotations

import argparse
import csv
import io
import itertools
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..files import write_atomic, write_atomic_bytes
from ..planning.run import plan
from ..safety.validator import validate_path
from ..scenario.load import MAX_ITERATIONS, MAX_POPULATION, MAX_WAYPOINTS
from ..scenario.model import Scenario
from .args import positive_int
from .study import limits_of, problem_of

# --grid KEY: (smallest, largest) value, the same limits as compare's options and the scenario file.
GRID_LIMITS: dict[str, tuple[int, int]] = {
    "population": (4, MAX_POPULATION),
    "iterations": (1, MAX_ITERATIONS),
    "waypoints": (1, MAX_WAYPOINTS),  # the scenario's planner.max_waypoints, compare's --waypoints
    "evaluations": (10, 10**9),  # an equal budget of cost evaluations (compare's --evaluations)
}

# The table, in column order. Parameters are the values the run used (the scenario's unless swept).
COLUMNS = ("scenario", "algorithm", "seed", "population", "iterations", "waypoints", "evaluation_budget",
           "status", "valid", "cost", "length_m", "gap_pct", "reference_m", "runtime_s", "evaluations")
PARAMETER_COLUMNS = ("population", "iterations", "waypoints", "evaluation_budget")


def grid_item(text: str) -> tuple[str, tuple[int, ...]]:
    """``KEY=V1,V2,...`` (argparse type of ``--grid``); the error names the key."""
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep:
        raise argparse.ArgumentTypeError(f"{text!r}: expected KEY=V1,V2,... with KEY one of {', '.join(GRID_LIMITS)}")
    if key not in GRID_LIMITS:
        raise argparse.ArgumentTypeError(f"{key or '(empty)'}: unknown parameter; choose from {', '.join(GRID_LIMITS)}")
    parse = positive_int(*GRID_LIMITS[key])
    out = []
    for part in values.split(","):
        try:
            out.append(parse(part.strip()))
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentTypeError(f"{key}: {exc}") from None
    return key, tuple(sorted(set(out)))


def merge_grid(items: Iterable[tuple[str, tuple[int, ...]]] | None) -> dict[str, tuple[int, ...]]:
    """The ``--grid`` options as one grid; a key given twice, or iterations with evaluations, is an error."""
    grid: dict[str, tuple[int, ...]] = {}
    for key, values in items or ():
        if key in grid:
            raise InputError(f"--grid {key}: given twice; list every value once: --grid {key}=A,B,...")
        grid[key] = values
    if "iterations" in grid and "evaluations" in grid:
        raise InputError("--grid iterations: not with --grid evaluations "
                         "(under a budget the iterations only cap a run)")
    return grid


@dataclass(frozen=True, order=True)
class Task:
    """One run. ``iterations`` is None under an evaluation budget (the run is then capped at the maximum)."""

    scenario: str
    algorithm: str
    population: int
    iterations: int | None
    waypoints: int
    evaluation_budget: int | None
    seed: int

    def setting(self) -> tuple[Any, ...]:
        return (self.scenario, self.algorithm, *(getattr(self, c) for c in PARAMETER_COLUMNS))


def build_tasks(scenarios: Sequence[Scenario], algorithms: Sequence[str], seeds: Sequence[int],
                grid: dict[str, tuple[int, ...]]) -> list[Task]:
    """Every scenario x algorithm x parameter set x seed, in the table's order."""
    tasks = set()
    for s in scenarios:
        cfg = s.planner
        budgets = grid.get("evaluations", (None,))
        for algorithm, population, iterations, waypoints, budget, seed in itertools.product(
                algorithms, grid.get("population", (cfg.population,)), grid.get("iterations", (cfg.iterations,)),
                grid.get("waypoints", (cfg.max_waypoints,)), budgets, seeds):
            tasks.add(Task(s.name, algorithm, population, iterations if budget is None else None, waypoints,
                           budget, seed))
    return sorted(tasks, key=sort_key)


def sort_key(t: Task | dict[str, Any]) -> tuple[Any, ...]:
    """The table's order: scenario, algorithm, parameters, seed (None before any number)."""
    get = (lambda c: getattr(t, c)) if isinstance(t, Task) else t.__getitem__
    key: list[Any] = [get("scenario"), get("algorithm")]
    for c in PARAMETER_COLUMNS:
        v = get(c)
        key.append((v is not None, v or 0))
    key.append(get("seed"))
    return tuple(key)


def run_task(scenario: Scenario, task: Task) -> dict[str, Any]:
    """Run one task as ``compare`` runs one seed; executed in a worker process.

    Returns the row without ``gap_pct``/``reference_m`` (the reference is computed once per
    scenario, elsewhere), plus ``history`` and ``path`` for the summary and the plot.
    """
    cfg = replace(scenario.planner, population=task.population, max_waypoints=task.waypoints,
                  iterations=task.iterations if task.iterations is not None else scenario.planner.iterations)
    problem = problem_of(scenario, cfg)
    iterations = task.iterations if task.evaluation_budget is None else MAX_ITERATIONS
    started = time.perf_counter()
    result = plan(problem, task.algorithm, seed=task.seed, iterations=iterations, population=task.population,
                  n_points=task.waypoints, max_leg_m=scenario.vehicle.max_leg_m,
                  max_evaluations=task.evaluation_budget)
    runtime_s = time.perf_counter() - started
    report = validate_path(result.path, scenario.world, limits_of(scenario), scenario.start, scenario.goal)
    return {
        "scenario": task.scenario, "algorithm": task.algorithm, "seed": task.seed,
        "population": task.population, "iterations": task.iterations, "waypoints": task.waypoints,
        "evaluation_budget": task.evaluation_budget,
        "status": result.status.value, "valid": bool(report.ok), "cost": float(result.breakdown.cost),
        "length_m": float(report.length_m), "runtime_s": runtime_s, "evaluations": int(result.evaluations),
        "history": result.history, "path": result.path,
    }


def with_gap(row: dict[str, Any], reference_m: float) -> dict[str, Any]:
    """The row with its gap to the reference (over valid runs only, as in ``compare``)."""
    gap = (row["length_m"] / reference_m - 1.0) * 100.0 if row["valid"] else None
    return {**row, "gap_pct": gap, "reference_m": reference_m}


def group_by_setting(rows: Iterable[dict[str, Any]]) -> dict[tuple[Any, ...], list[dict[str, Any]]]:
    """Rows of one (scenario, algorithm, parameter set), seeds in order, settings in table order."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in sorted(rows, key=sort_key):
        groups.setdefault((r["scenario"], r["algorithm"], *(r[c] for c in PARAMETER_COLUMNS)), []).append(r)
    return groups


def setting_label(setting: dict[str, Any], columns: Sequence[str] = PARAMETER_COLUMNS) -> list[str]:
    """``["population=20", "iterations=50"]``: the set parameters among ``columns``."""
    names = {"evaluation_budget": "evaluations"}
    return [f"{names.get(c, c)}={setting[c]}" for c in columns if setting[c] is not None]


# ---------------------------------------------------------------------------------------------
# The table file
# ---------------------------------------------------------------------------------------------


def check_table_target(path: Path) -> None:
    """``--out`` must be .csv, or .parquet with pyarrow importable; checked before any run."""
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise InputError(f"--out {path}: the file must end in .csv or .parquet")
    if path.is_dir():
        raise InputError(f"--out {path}: is a folder")
    if suffix == ".parquet":
        import importlib.util

        if importlib.util.find_spec("pyarrow") is None:
            raise InputError(f"--out {path}: writing Parquet needs pyarrow (pip install pyarrow); or write a .csv")


def write_table(path: Path, rows: Sequence[dict[str, Any]]) -> Path:
    """The rows (table columns only) to CSV or Parquet, atomically."""
    rows = [{c: r[c] for c in COLUMNS} for r in rows]
    if path.suffix.lower() == ".parquet":
        write_atomic_bytes(path, _parquet_bytes(rows))
    else:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)  # None is written as an empty field; floats as repr (they round-trip)
        write_atomic(path, buf.getvalue())
    return path


def _parquet_bytes(rows: list[dict[str, Any]]) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    types = {"scenario": pa.string(), "algorithm": pa.string(), "status": pa.string(), "valid": pa.bool_(),
             "seed": pa.int64(), "population": pa.int64(), "iterations": pa.int64(), "waypoints": pa.int64(),
             "evaluation_budget": pa.int64(), "evaluations": pa.int64()}
    schema = pa.schema([(c, types.get(c, pa.float64())) for c in COLUMNS])
    buf = io.BytesIO()
    pq.write_table(pa.Table.from_pylist(rows, schema=schema), buf)
    return buf.getvalue()


def read_csv_table(path: Path) -> list[dict[str, Any]]:
    """A table written by :func:`write_table` (CSV) back as typed rows."""
    ints = {"seed", "population", "iterations", "waypoints", "evaluation_budget", "evaluations"}
    floats = {"cost", "length_m", "gap_pct", "reference_m", "runtime_s"}

    def typed(c: str, v: str) -> Any:
        if v == "":
            return None
        if c in ints:
            return int(v)
        if c in floats:
            return float(v)
        if c == "valid":
            return v == "True"
        return v

    with open(path, newline="", encoding="utf-8") as f:
        return [{c: typed(c, v) for c, v in r.items()} for r in csv.DictReader(f)]
