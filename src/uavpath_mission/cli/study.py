"""Shared by ``plan`` and ``compare``: a scenario's problem, limits and reference optimum."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..errors import InputError
from ..safety.validator import PathLimits

if TYPE_CHECKING:
    from ..planning.optimum import Reference
    from ..planning.problem import PlanningProblem
    from ..scenario.model import PlannerConfig, Scenario


def problem_of(scenario: Scenario, cfg: PlannerConfig) -> PlanningProblem:
    from ..planning.problem import make_problem  # the cost kernels' module: only when a problem is built

    v = scenario.vehicle
    try:
        return make_problem(scenario.world, scenario.start, scenario.goal, margin_m=v.safety_margin_m,
                            min_agl_m=v.min_agl_m, max_agl_m=v.max_agl_m, op_range_m=v.op_range_m,
                            w1=cfg.w1, w2=cfg.w2)
    except InputError as exc:
        raise InputError(f"{scenario.source}: {exc}") from None


def limits_of(scenario: Scenario) -> PathLimits:
    v = scenario.vehicle
    return PathLimits(v.safety_margin_m, v.min_agl_m, v.max_agl_m, v.op_range_m, v.max_leg_m)


def reference_of(scenario: Scenario) -> Reference:
    """Exact in 2-D (tangent graph); a refined upper bound in 3-D."""
    from ..planning.optimum import reference_path_3d, shortest_path_2d  # compare and sweep only, not plan

    v = scenario.vehicle
    if scenario.world.dimensions == 2:
        return shortest_path_2d(scenario.world, scenario.start, scenario.goal, v.safety_margin_m)
    band = scenario.world.height_band(v.safety_margin_m, v.min_agl_m, v.max_agl_m)
    return reference_path_3d(scenario.world, scenario.start, scenario.goal, v.safety_margin_m, band)
