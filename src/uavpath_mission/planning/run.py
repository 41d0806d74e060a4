"""Run a planner by name with a seed: the one place a random generator is created."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from ..core._jit import thread_count
from ..core._jit import threads as numba_threads
from ..core.arrays import N_TERMS
from ..core.cost import batch_terms
from ..core.encoding import line_points
from .problem import PlanningProblem, PlanResult, Progress, Termination
from .registry import make_planner

# A parallel batch pays only when one call holds enough work to be worth waking the other
# threads, which sleep between calls (core/_jit.py): measured on 2 cores, a 70 us call ran at
# 0.7x on two threads, 0.2-0.5 ms at 1.2-1.5x, 5 ms at 1.9x (benchmarks/results/kernel_throughput.md).
PARALLEL_MIN_CALL_S = 2.5e-4


def plan(problem: PlanningProblem, algorithm: str, *, seed: int, iterations: int, population: int,
         n_points: int, max_leg_m: float | None = None, max_seconds: float | None = None,
         max_evaluations: int | None = None, progress: Progress | None = None,
         threads: int | None = None) -> PlanResult:
    """Plan with ``algorithm``; the same seed gives the same path, bit for bit, on any number of
    threads. ``threads`` None picks one thread or Numba's current count (``threads_for``)."""
    planner = make_planner(algorithm, population=population, n_points=n_points)
    rng = np.random.default_rng(seed)
    chosen = threads if threads is not None else threads_for(problem, population, n_points)
    with numba_threads(chosen):
        result = planner.solve(problem, Termination(iterations, max_seconds, max_evaluations), rng, progress)
    path = result.path
    if max_leg_m is not None:
        path = split_long_legs(path, max_leg_m)
    return replace(result, path=path, seed=seed)


def threads_for(problem: PlanningProblem, population: int, n_points: int,
                min_call_s: float = PARALLEL_MIN_CALL_S) -> int:
    """1 when scoring one population takes under ``min_call_s`` on one thread, else Numba's
    current thread count. Timed on ``population`` straight paths of ``n_points`` points (the
    best of three calls, after one that loads the kernel)."""
    available = thread_count()
    if available <= 1 or min_call_s == math.inf:
        return 1
    if min_call_s <= 0.0:
        return available
    inner = line_points(problem.departure, problem.arrival, n_points)
    paths = np.ascontiguousarray(np.repeat(problem.full_path(inner)[None], population, axis=0))
    out = np.empty((population, N_TERMS))
    with numba_threads(1):
        batch_terms(paths, problem.arrays, problem.params, out)
        best = math.inf
        for _ in range(3):
            started = time.perf_counter()
            batch_terms(paths, problem.arrays, problem.params, out)
            best = min(best, time.perf_counter() - started)
    return 1 if best < min_call_s else available


def split_long_legs(path: np.ndarray, max_leg_m: float) -> np.ndarray:
    """Insert evenly spaced points so no leg is longer than ``max_leg_m`` (same geometry).

    Vertical take-off and landing legs are left whole: they are exempt from the ground
    clearance only as the first and last leg of the path.
    """
    out = [path[0]]
    last = len(path) - 2
    for j in range(len(path) - 1):
        a, b = path[j], path[j + 1]
        vertical = a[0] == b[0] and a[1] == b[1]
        n = 1 if (vertical and j in (0, last)) else max(1, math.ceil(np.linalg.norm(b - a) / max_leg_m))
        out.extend(a + (b - a) * (i / n) for i in range(1, n))
        out.append(b)
    return np.array(out)
