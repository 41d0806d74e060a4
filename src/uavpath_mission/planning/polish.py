"""The final refinement every population planner may end with (``core.polish``).

A planner hands over its best path and an evaluation budget; a clean path comes back no longer,
usually shorter, and still clean by the cost kernel's exact tests. A refined path ends on the
kernel's boundary, which lies ``KERNEL_EXTRA_MARGIN_M`` outside the safety margin, so its mission
items survive rounding. A path that collides or is out of range is returned as it is: there is
no feasible ridge to slide along.
"""

from __future__ import annotations

import dataclasses
from dataclasses import replace

import numpy as np

from ..core.polish import polish_path
from .problem import PlanningProblem, PlanResult, PlanStatus, Termination

SIGMA0 = 0.05  # first step, in mean leg lengths: the path is already near a local optimum


def polish(problem: PlanningProblem, path: np.ndarray, max_evaluations: int,
           rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """(refined copy of ``path``, evaluations spent); the fixed head and tail never move."""
    out = np.ascontiguousarray(path, dtype=np.float64).copy()
    first = problem.head.shape[0]
    last = out.shape[0] - problem.tail.shape[0]
    if max_evaluations < 2 or last <= first:
        return out, 0
    unit_m = float(np.linalg.norm(np.diff(out, axis=0), axis=1).sum()) / (out.shape[0] - 1)
    evals, _ = polish_path(out, first, last, problem.free_dims, max(unit_m, 1e-9), SIGMA0, problem.lo,
                           problem.hi, problem.arrays, problem.params.op_range_m, int(max_evaluations), rng)
    return out, int(evals)


def split_budget(stop: Termination, share: float, population: int) -> tuple[Termination, int]:
    """(termination for the population phase, evaluations kept for the refinement).

    With an evaluation budget the refinement's share comes out of it; without one, it is
    ``share`` of what the run would spend at one evaluation per member per iteration.
    """
    if share <= 0.0:
        return stop, 0
    if stop.max_evaluations is not None:
        kept = int(share * stop.max_evaluations)
        return replace(stop, max_evaluations=stop.max_evaluations - kept), kept
    return stop, int(share * population * (stop.max_iters + 1))


def refine_result(problem: PlanningProblem, result: PlanResult, evaluations: int,
                  rng: np.random.Generator) -> PlanResult:
    """``result`` with its path refined on ``evaluations`` more: the refinement counts as part of
    the last iteration, and ``params`` records what it spent and the cost it started from."""
    if evaluations <= 0:
        return result
    path, spent = polish(problem, result.path, evaluations, rng)
    breakdown = problem.evaluate(path)
    history = result.history.copy()
    if history.size:
        history[-1] = min(history[-1], breakdown.cost)
    params = dict(result.params) | {"polish_evaluations": spent, "cost_before_polish": result.breakdown.cost}
    status = PlanStatus.EXACT if breakdown.feasible else PlanStatus.INFEASIBLE
    return dataclasses.replace(result, status=status, path=path, breakdown=breakdown, history=history,
                               evaluations=result.evaluations + spent, params=params)
