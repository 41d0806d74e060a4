"""BOA adapter: Arora & Singh's parameters plus the intelligent throwing agent (core.boa)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import ClassVar

import numpy as np

from ..core.arrays import N_TERMS
from ..core.boa import BoaSettings, boa_iterate, weighted
from ..core.cost import batch_terms
from ..core.encoding import decode_masked_into
from .base import Encoding, finish, run_chunked
from .polish import refine_result, split_budget
from .problem import PlannerSpecs, PlanningProblem, PlanResult, Progress, Termination


@dataclass(frozen=True)
class BoaParams:
    population: int = 50
    n_points: int = 5  # K, the most intermediate points; the agent deletes and re-inserts them
    p: float = 0.62  # switch probability (global move); Arora & Singh 0.8 (see docs/algorithms/boa.md)
    c0: float = 0.01  # initial sensory modality
    a: float = 0.34  # power exponent; Arora & Singh 0.1
    agent: bool = True  # the intelligent throwing agent (False: canonical BOA, for ablations)
    stall_iters: int = 4  # iterations without improvement before a butterfly is thrown
    ratio_max: float = 1.42  # length / straight distance that counts as a poor path
    throw0: float = 0.85  # first throw length, in normalised units (1 = half the bounds)
    s0: float = 0.35  # step-dependent penalty: weights start at s0 * (w1, w2)
    free_share: float = 0.2  # share of the first population seeded through free cells
    polish_share: float = 0.15  # share of the evaluations for the final refinement (planning.polish)


def schedule_length(it0: int, evaluations: float, stop: Termination, population: int) -> int:
    """The run length T that BOA's schedules (c, throw length, penalty) count towards.

    Without an evaluation budget it is ``stop.max_iters``. With one, throws make the cost of an
    iteration vary, so T is re-estimated between chunks from the evaluations spent so far: the
    schedules then end when the budget does, not when an iteration count would have.
    """
    if stop.max_evaluations is None:
        return stop.max_iters
    per_iter = (evaluations - population) / it0 if it0 > 0 else population * 1.8
    remaining = max(0.0, stop.max_evaluations - evaluations)
    return int(min(stop.max_iters, max(it0 + 1, it0 + remaining / max(per_iter, 1.0))))


class BoaPlanner:
    name: ClassVar[str] = "boa"
    specs: ClassVar[PlannerSpecs] = PlannerSpecs(stochastic=True, anytime=True, uses_decomposition=False)

    def __init__(self, params: BoaParams = BoaParams()):
        self.params = params

    @classmethod
    def from_settings(cls, *, population: int, n_points: int) -> BoaPlanner:
        return cls(BoaParams(population=population, n_points=n_points))

    def solve(self, problem: PlanningProblem, stop: Termination, rng: np.random.Generator,
              progress: Progress | None = None) -> PlanResult:
        prm = self.params
        # The agent's last task is "improving the final path": a share of the budget is kept for
        # refining the elite (planning.polish), which moves all its points at once.
        stop, polish_evals = split_budget(stop, prm.polish_share, prm.population)
        enc = Encoding(problem, prm.n_points)
        us = enc.initial_population(prm.population, rng, prm.free_share)
        active = np.ones((prm.population, prm.n_points), dtype=np.uint8)
        terms = np.empty((prm.population, N_TERMS))
        batch_terms(enc.decode(us), problem.arrays, problem.params, terms)
        w1, w2 = problem.params.w1, problem.params.w2
        true = np.array([weighted(t, w1, w2) for t in terms])
        i_best = int(np.argmin(true))
        elite_u, elite_active = us[i_best].copy(), active[i_best].copy()
        straight_m = max(float(np.linalg.norm(problem.arrival - problem.departure)), 1e-9)
        cfg = BoaSettings(prm.p, prm.a, float(prm.stall_iters), prm.ratio_max, prm.throw0, prm.s0,
                          1.0 if prm.agent else 0.0)
        stall = np.zeros(prm.population, dtype=np.int64)
        counts = np.array([float(prm.population), 0.0])  # evaluations, throws
        history = np.empty(stop.max_iters)
        state = {"elite": float(true[i_best]), "c": prm.c0}

        def step(it0: int, n: int) -> float:
            # Fragrance divides the cost by the straight-line length, so step sizes do not
            # depend on the world's scale or units.
            state["elite"], state["c"] = boa_iterate(
                us, active, terms, stall, elite_u, elite_active, state["elite"], state["c"], history, counts,
                it0, n, schedule_length(it0, counts[0], stop, prm.population), cfg, straight_m, straight_m,
                *enc.kernel_args(), rng)
            return state["elite"]

        iters = run_chunked(step, stop, progress, prm.population, lambda: int(counts[0]))
        full = np.empty((problem.head.shape[0] + prm.n_points + problem.tail.shape[0], 3))
        decode_masked_into(elite_u, elite_active, *enc.kernel_args()[:6], full)
        keep = np.r_[np.ones(problem.head.shape[0], bool), elite_active.astype(bool), np.ones(problem.tail.shape[0], bool)]
        info = asdict(prm) | {"throws": int(counts[1]), "points_used": int(elite_active.sum())}
        result = finish(problem, full[keep], history, iters, int(counts[0]), self.name, info)
        return refine_result(problem, result, polish_evals, rng)
