"""PSO adapter: constriction PSO (Clerc & Kennedy 2002), run by ``core.pso.pso_iterate``.

Same waypoint encoding (``core.encoding``), same initial population and same cost as BOA, so
a comparison at equal ``population`` and iterations is one at equal evaluation budgets. See
``docs/algorithms/pso.md`` for the symbols and why these defaults.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import ClassVar

import numpy as np

from ..core.cost import batch_cost
from ..core.pso import pso_iterate
from .base import Encoding, finish, run_chunked
from .polish import refine_result, split_budget
from .problem import PlannerSpecs, PlanningProblem, PlanResult, Progress, Termination


@dataclass(frozen=True)
class PsoParams:
    population: int = 50
    n_points: int = 5  # K, intermediate points
    # Constriction (Clerc & Kennedy 2002): chi = 0.7298 with phi = 4.1, i.e. w = chi and
    # c1 = c2 = chi * 2.05 = 1.49618. Set w_start = 0.9, w_end = 0.4, c1 = c2 = 2.0 for the
    # linearly decreasing inertia of Shi & Eberhart 1998.
    w_start: float = 0.7298
    w_end: float = 0.7298
    c1: float = 1.49618  # cognitive acceleration
    c2: float = 1.49618  # social acceleration
    # |v| <= vmax_frac * (range of a normalised coordinate, 2): 0.5 * 2 = 1 = X_max, the
    # clamp Eberhart & Shi (2000) recommend with constriction.
    vmax_frac: float = 0.5
    # Off by default, so the planner stays canonical; BOA's share (0.15) makes it comparable
    # with BOA's final refinement (benchmarks/planner_goals).
    polish_share: float = 0.0
    free_share: float = 0.25  # as BOA: share of the first swarm seeded through free cells


class PsoPlanner:
    name: ClassVar[str] = "pso"
    specs: ClassVar[PlannerSpecs] = PlannerSpecs(stochastic=True, anytime=True, uses_decomposition=False)

    def __init__(self, params: PsoParams = PsoParams()):
        self.params = params

    @classmethod
    def from_settings(cls, *, population: int, n_points: int) -> PsoPlanner:
        return cls(PsoParams(population=population, n_points=n_points))

    def solve(self, problem: PlanningProblem, stop: Termination, rng: np.random.Generator,
              progress: Progress | None = None) -> PlanResult:
        prm = self.params
        stop, polish_evals = split_budget(stop, prm.polish_share, prm.population)
        enc = Encoding(problem, prm.n_points)
        us = enc.initial_population(prm.population, rng, prm.free_share)
        vel = np.zeros_like(us)  # zero initial velocity (Engelbrecht 2012): no early roaming
        cost = np.empty(prm.population)
        batch_cost(enc.decode(us), problem.arrays, problem.params, cost)
        pbest_u = us.copy()
        pbest_cost = cost.copy()
        i_best = int(np.argmin(cost))
        best_u = us[i_best].copy()
        state = {"best": float(cost[i_best]), "iters": 0}
        history = np.empty(stop.max_iters)
        vmax = prm.vmax_frac * 2.0

        def step(it0: int, n: int) -> float:
            state["best"] = pso_iterate(
                us, vel, cost, pbest_u, pbest_cost, best_u, state["best"], history, it0, n,
                stop.max_iters, prm.w_start, prm.w_end, prm.c1, prm.c2, vmax,
                *enc.kernel_args(), rng)
            state["iters"] = it0 + n
            return state["best"]

        # One evaluation per particle for the initial swarm, then one per particle per iteration.
        iters = run_chunked(step, stop, progress, prm.population,
                            lambda: prm.population * (1 + state["iters"]))
        path = enc.decode(best_u)[0]
        result = finish(problem, path, history, iters, prm.population * (iters + 1), self.name, asdict(prm))
        return refine_result(problem, result, polish_evals, rng)
