"""ACO_R adapter (Socha & Dorigo 2008), run by ``core.aco.aco_iterate``.

Same waypoint encoding, same initial population (of archive size) and same cost as BOA and PSO;
the ants per iteration are the planner's ``population``. ACO_R rather than a graph ACO: see
``core/aco.py`` and ``docs/algorithms/aco.md``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import ClassVar

import numpy as np

from ..core.aco import aco_iterate
from ..core.cost import batch_cost
from .base import Encoding, finish, run_chunked
from .polish import refine_result, split_budget
from .problem import PlannerSpecs, PlanningProblem, PlanResult, Progress, Termination


@dataclass(frozen=True)
class AcoParams:
    population: int = 50  # m, ants (new solutions) per iteration
    n_points: int = 5  # K, intermediate points
    archive: int = 50  # k, archive size (Socha & Dorigo: 50)
    q: float = 1e-4  # locality (Socha & Dorigo: 1e-4, i.e. every ant follows the best entry)
    xi: float = 0.85  # deviation factor (Socha & Dorigo: 0.85)
    # Off by default, so the planner stays canonical; BOA's share (0.15) makes it comparable
    # with BOA's final refinement (benchmarks/planner_goals).
    polish_share: float = 0.0
    free_share: float = 0.25  # as BOA: share of the first archive seeded through free cells


class AcoPlanner:
    name: ClassVar[str] = "aco"
    specs: ClassVar[PlannerSpecs] = PlannerSpecs(stochastic=True, anytime=True, uses_decomposition=False)

    def __init__(self, params: AcoParams = AcoParams()):
        if params.archive < 2:
            raise ValueError("ACO_R needs an archive of at least 2 solutions")
        self.params = params

    @classmethod
    def from_settings(cls, *, population: int, n_points: int) -> AcoPlanner:
        return cls(AcoParams(population=population, n_points=n_points))

    def solve(self, problem: PlanningProblem, stop: Termination, rng: np.random.Generator,
              progress: Progress | None = None) -> PlanResult:
        prm = self.params
        stop, polish_evals = split_budget(stop, prm.polish_share, prm.population)
        enc = Encoding(problem, prm.n_points)
        arch_u = enc.initial_population(prm.archive, rng, prm.free_share)
        arch_cost = np.empty(prm.archive)
        batch_cost(enc.decode(arch_u), problem.arrays, problem.params, arch_cost)
        order = np.argsort(arch_cost, kind="mergesort")
        arch_u = np.ascontiguousarray(arch_u[order])
        arch_cost = np.ascontiguousarray(arch_cost[order])
        trials = np.empty((prm.population, enc.n_vars))
        history = np.empty(stop.max_iters)
        state = {"best": float(arch_cost[0]), "iters": 0}

        def step(it0: int, n: int) -> float:
            state["best"] = aco_iterate(arch_u, arch_cost, trials, history, it0, n, prm.q, prm.xi,
                                        *enc.kernel_args(), rng)
            state["iters"] = it0 + n
            return state["best"]

        # The initial archive (k evaluations), then one evaluation per ant per iteration.
        iters = run_chunked(step, stop, progress, prm.population,
                            lambda: prm.archive + prm.population * state["iters"])
        path = enc.decode(arch_u[0])[0]
        result = finish(problem, path, history, iters, prm.archive + prm.population * iters, self.name,
                        asdict(prm))
        return refine_result(problem, result, polish_evals, rng)
