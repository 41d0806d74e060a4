"""Shared by ``plan`` and ``compare``: a scenario's problem, limits and reference optimum."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..errors import InputError, PlanningError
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
    try:
        if scenario.world.dimensions == 2:
            return shortest_path_2d(scenario.world, scenario.start, scenario.goal, v.safety_margin_m)
        band = scenario.world.height_band(v.safety_margin_m, v.min_agl_m, v.max_agl_m)
        return reference_path_3d(scenario.world, scenario.start, scenario.goal, v.safety_margin_m, band)
    except PlanningError:
        if scenario.world.dimensions == 2:  # the tangent graph is exact: no path exists
            raise impossible_world(scenario) from None
        raise PlanningError(f"{scenario.source}: the 3-D reference search (a lattice, not a proof) found no "
                            "collision-free path from the start to the goal") from None


def impossible_world(scenario: Scenario) -> InputError:
    """The README's "impossible world": bad input, exit 2."""
    return InputError(f"{scenario.source}: impossible world: no collision-free path joins the start and the goal "
                      f"(exact 2-D search, obstacles grown by the {scenario.vehicle.safety_margin_m:g} m safety margin)")


def proven_impossible(scenario: Scenario) -> bool:
    """Whether a planner's failure is the world's: only the exact 2-D search can tell."""
    if scenario.world.dimensions != 2:
        return False
    try:
        reference_of(scenario)
    except InputError:
        return True
    return False
