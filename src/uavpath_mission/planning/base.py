"""Helpers shared by the planner adapters: populations, chunked runs, results."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from ..core.encoding import decode_batch, line_points
from .problem import PlanningProblem, PlanResult, PlanStatus, Progress, Termination
from .seeding import cell_point_seeds, graph_route_seeds

# Iterations per kernel call: the wall-clock limit and the progress bar are checked in between.
CHUNK_ITERS = 10


class Encoding:
    """The normalised waypoint encoding of ``core.encoding`` for one problem and K points."""

    def __init__(self, problem: PlanningProblem, n_points: int):
        self.problem = problem
        self.n_points = n_points
        self.line = line_points(problem.departure, problem.arrival, n_points)
        self.half_m = np.ascontiguousarray((problem.hi - problem.lo) / 2.0)
        self.n_vars = n_points * problem.free_dims

    def decode(self, us: np.ndarray) -> np.ndarray:
        us = np.ascontiguousarray(np.atleast_2d(us), dtype=np.float64)
        p = self.problem
        paths = np.empty((us.shape[0], p.head.shape[0] + self.n_points + p.tail.shape[0], 3))
        decode_batch(us, self.line, self.half_m, p.lo, p.hi, p.head, p.tail, paths)
        return paths

    def kernel_args(self) -> tuple:
        p = self.problem
        return (self.line, self.half_m, p.lo, p.hi, p.head, p.tail, p.arrays, p.params)

    def initial_population(self, n_pop: int, rng: np.random.Generator, free_share: float = 0.0) -> np.ndarray:
        """Half near the straight line (small offsets), the rest uniform over the bounds.

        With ``free_share`` > 0 that share of the population instead starts from the
        decomposition's free space (``seeding.py``): half on shortest cell routes, half on
        random free points.
        """
        us = rng.uniform(-1.0, 1.0, size=(n_pop, self.n_vars))
        near = n_pop // 2
        us[:near] *= rng.uniform(0.0, 0.3, size=(near, 1))
        us[0] = 0.0  # the straight line itself
        n_seed = min(int(round(n_pop * free_share)), n_pop - near)
        free = self.problem.free_space if n_seed else None
        if free is not None:
            p, k = self.problem, self.n_points
            n_route = n_seed // 2
            seeds = [cell_point_seeds(free, p.departure, p.arrival, n_seed - n_route, k, rng)]
            trees = p.route_trees if n_route else None
            if trees is not None:
                seeds.append(graph_route_seeds(trees, p.arrays, p.lo, p.hi, n_route, k, rng))
            pts = np.concatenate(seeds)
            us[n_pop - len(pts):] = self.encode(pts)
        return us

    def encode(self, points: np.ndarray) -> np.ndarray:
        """(n, K, 3) points -> (n, K * d) normalised coordinates (clipped to [-1, 1])."""
        d = self.problem.free_dims
        u = (points[..., :d] - self.line[None, :, :d]) / self.half_m[:d]
        return np.clip(u, -1.0, 1.0).reshape(len(points), self.n_points * d)


def run_chunked(step: Callable[[int, int], float | None], stop: Termination, progress: Progress | None,
                evals_per_iter: int, evaluations: Callable[[], int]) -> int:
    """Call ``step(it0, n)`` in chunks until ``stop``; returns the iterations run.

    ``step`` runs ``n`` iterations from ``it0`` and returns the best cost so far, or None once
    the planner has finished early (APF at the goal or stuck);
    ``evaluations()`` is the number of cost evaluations spent so far. Near an evaluation budget
    the chunks shrink, using the larger of ``evals_per_iter`` and the cost per iteration seen so
    far as the estimate, so a run overshoots the budget by about one iteration.
    """
    started = time.monotonic()
    first = evaluations()
    done = 0
    while done < stop.max_iters:
        n = min(CHUNK_ITERS, stop.max_iters - done)
        if stop.max_evaluations is not None:
            spent = evaluations()
            remaining = stop.max_evaluations - spent
            if remaining <= 0:
                break
            # The observed cost of an iteration (BOA's throws make it vary) when it is higher.
            per_iter = max(evals_per_iter, (spent - first) / done if done else 0.0, 1.0)
            n = min(n, max(1, int(remaining // per_iter)))
        best = step(done, n)
        if best is None:
            break
        done += n
        if progress is not None:
            progress(done, stop.max_iters, best)
        if stop.max_seconds is not None and time.monotonic() - started >= stop.max_seconds:
            break
    return done


def finish(problem: PlanningProblem, path: np.ndarray, history: np.ndarray, iterations: int,
           evaluations: int, planner: str, params: dict) -> PlanResult:
    """The result of a run; ``seed`` is filled in by ``run.plan``, which owns the generator."""
    breakdown = problem.evaluate(path)
    status = PlanStatus.EXACT if breakdown.feasible else PlanStatus.INFEASIBLE
    return PlanResult(status, path, breakdown, history[:iterations].copy(), iterations, evaluations,
                      planner, params, seed=-1)
