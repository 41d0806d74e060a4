"""The final refinement as PSO and ACO can take it too (off by default): budget kept, path no worse."""

import numpy as np
import pytest
from worlds import sphere_problem

from uavpath_mission.planning.aco import AcoParams, AcoPlanner
from uavpath_mission.planning.problem import PlanStatus, Termination
from uavpath_mission.planning.pso import PsoParams, PsoPlanner
from uavpath_mission.safety.validator import PathLimits, validate_path


@pytest.mark.parametrize("planner", [PsoPlanner(PsoParams(population=20, n_points=3, polish_share=0.2)),
                                     AcoPlanner(AcoParams(population=20, n_points=3, polish_share=0.2))],
                         ids=["pso", "aco"])
def test_refinement_spends_its_share_of_the_budget_and_never_lengthens_the_path(planner):
    problem = sphere_problem()
    r = planner.solve(problem, Termination(max_iters=10_000, max_evaluations=2_000), np.random.default_rng(4))
    spent = r.params["polish_evaluations"]
    assert 0 < spent <= 400
    assert r.evaluations <= 2_000 + 20
    assert r.breakdown.cost <= r.params["cost_before_polish"]
    assert r.history[-1] == pytest.approx(r.breakdown.cost)
    assert r.status is PlanStatus.EXACT
    assert validate_path(r.path, problem.world, PathLimits(1.0, 0.0, 100.0, 1000.0, None)).ok


def test_canonical_pso_has_no_refinement():
    r = PsoPlanner(PsoParams(population=20, n_points=3)).solve(sphere_problem(), Termination(30),
                                                              np.random.default_rng(1))
    assert "polish_evaluations" not in r.params and r.evaluations == 20 * 31
