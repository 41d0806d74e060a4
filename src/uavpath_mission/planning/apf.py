"""Artificial potential field adapter (Khatib 1986), run by ``core.apf.apf_descend``.

APF is deterministic: ``solve`` never draws from ``rng`` (the seed is recorded in the result by
``run.plan`` like for every planner, but it changes nothing). It descends from the departure
(the top of the take-off climb, if any) towards the arrival with a fixed step along the
normalised force and stops at the goal, when stuck in a local minimum, or at ``max_steps``.

* **Iterations.** One iteration is ``ceil(max_steps / stop.max_iters)`` descent steps, so the
  termination's iteration count only sets how often the progress bar and the wall-clock limit
  are checked: the step cap is ``max_steps`` (and the evaluation budget, if any).
* **History.** As for every planner, ``history[i]`` is the best cost (Eq. 21) after iteration
  ``i``. APF has a path only when it stops: every entry is NaN but the last, the cost of the
  path it returns. (It used to hold the distance left to the goal, which ``compare`` then drew
  on the cost axis beside the other planners' costs.) The progress bar gets NaN too.
* **Evaluations** are force evaluations, one per step.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import ClassVar

import numpy as np

from ..core.apf import (
    APF_REACHED,
    APF_RUNNING,
    APF_STUCK,
    apf_descend,
    simplify_trajectory,
)
from .base import finish, run_chunked
from .problem import (
    PlannerSpecs,
    PlanningProblem,
    PlanResult,
    PlanStatus,
    Progress,
    Termination,
)


@dataclass(frozen=True)
class ApfParams:
    zeta: float = 1.0  # attractive gain (force per metre inside d_star_m)
    d_star_m: float = 5.0  # quadratic attraction up to here, conic (bounded) beyond
    eta: float = 40.0  # repulsive gain, m^3 per unit force
    influence_m: float = 2.0  # rho_0: solids and the ground band repel only within this
    goal_shield_m: float = 5.0  # repulsion fades as (distance to goal / this)^2 near the goal
    step_m: float = 0.2  # alpha: fixed step along F / |F|
    goal_tol_m: float = 0.3  # the goal is reached within this distance
    window: int = 40  # steps over which the best distance to the goal must improve ...
    min_progress_m: float = 0.2  # ... by at least this much, else the descent is stuck
    force_eps: float = 1e-9  # |F| below this is a cancelled field: stuck
    max_steps: int = 5000  # hard step cap (a reported failure, not stuck)
    simplify_m: float = 0.2  # Douglas-Peucker tolerance of the returned path (one step)


class ApfPlanner:
    name: ClassVar[str] = "apf"
    specs: ClassVar[PlannerSpecs] = PlannerSpecs(stochastic=False, anytime=False, uses_decomposition=False)

    def __init__(self, params: ApfParams = ApfParams()):
        self.params = params

    @classmethod
    def from_settings(cls, *, population: int, n_points: int) -> ApfPlanner:
        """The shared settings mean nothing to APF (no population, no fixed waypoint count)."""
        del population, n_points
        return cls()

    def solve(self, problem: PlanningProblem, stop: Termination, rng: np.random.Generator,
              progress: Progress | None = None) -> PlanResult:
        del rng  # deterministic: see the module docstring
        prm = self.params
        departure = np.ascontiguousarray(problem.departure, dtype=np.float64)
        arrival = np.ascontiguousarray(problem.arrival, dtype=np.float64)
        planar = 1.0 if problem.free_dims == 2 else 0.0
        traj = np.zeros((prm.max_steps + 1, 3))
        traj[0] = departure
        best = np.empty(prm.max_steps + 1)
        best[0] = float(np.linalg.norm(arrival - departure))
        n_iters = max(1, stop.max_iters)
        per_iter = max(1, math.ceil(prm.max_steps / n_iters))
        # The descent records the distance left to the goal per iteration: its own bookkeeping.
        to_goal_m = np.zeros(n_iters)
        run = {"state": APF_RUNNING, "k": 0, "iters": 0}

        def step(it0: int, n: int) -> float | None:
            del it0  # history is indexed by the iterations actually run
            if run["state"] != APF_RUNNING or run["k"] >= prm.max_steps:
                return None  # reached, stuck or out of steps: nothing left to run
            state, k, iters = apf_descend(
                traj, best, run["k"], to_goal_m, run["iters"], n, per_iter, prm.max_steps, arrival,
                prm.zeta, prm.d_star_m, prm.eta, prm.influence_m, prm.goal_shield_m, prm.step_m,
                prm.goal_tol_m, prm.window, prm.min_progress_m, prm.force_eps, planar,
                problem.lo, problem.hi, problem.arrays)
            run.update(state=int(state), k=int(k), iters=run["iters"] + int(iters))
            return math.nan  # no path, so no cost, until the descent stops

        run_chunked(step, stop, progress, per_iter, lambda: run["k"])
        state, k, iters = run["state"], run["k"], run["iters"]

        reached = state == APF_REACHED
        raw = traj[: k + 1]
        if reached and not np.array_equal(raw[-1], arrival):
            raw = np.vstack([raw, arrival])
        raw = np.ascontiguousarray(raw)
        if len(raw) == 1:
            raw = np.vstack([raw, raw])  # a path has at least two points
        kept = raw[simplify_trajectory(raw, prm.simplify_m, problem.arrays)]
        parts = [problem.head[:-1], kept]
        if reached:
            parts.append(problem.tail[1:])
        path = np.ascontiguousarray(np.vstack(parts))

        history = np.full(iters, math.nan)
        result = finish(problem, path, history, iters, k, self.name, asdict(prm))
        if iters:
            history[-1] = result.breakdown.cost
            result = replace(result, history=history)
        if reached:
            return result
        if state == APF_STUCK:
            return replace(result, status=PlanStatus.STUCK, stuck_at=traj[k].copy())
        return replace(result, status=PlanStatus.INFEASIBLE)
