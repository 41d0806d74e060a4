"""The first BOA through the planning contract: reproducible, in bounds, validator-clean."""

import math

import numpy as np
import pytest
from worlds import problem_for

from uavpath_mission.errors import InputError
from uavpath_mission.planning.problem import PlanStatus
from uavpath_mission.planning.run import plan, split_long_legs
from uavpath_mission.world.obstacles import Sphere
from uavpath_mission.world.terrain import Peak, Terrain
from uavpath_mission.world.world import World


def open_world():
    return World(3, (0.0, 0.0, 0.0), (50.0, 50.0, 50.0))


def run(problem, seed=1, iterations=60, population=20, n_points=3):
    return plan(problem, "boa", seed=seed, iterations=iterations, population=population, n_points=n_points)


def test_best_cost_never_rises_and_result_stays_in_bounds():
    w = World(3, (0.0, 0.0, 0.0), (30.0, 30.0, 30.0), (Sphere((15.0, 15.0, 15.0), 5.0),))
    r = run(problem_for(w, (2.0, 2.0, 2.0), (28.0, 28.0, 28.0)))
    assert np.all(np.diff(r.history) <= 0.0)
    assert r.history[-1] == pytest.approx(r.breakdown.cost)
    assert np.all(r.path >= 0.0) and np.all(r.path <= 30.0)
    # 20 butterflies, 60 iterations, plus 8 throws (and at most one deletion test) per throw,
    # plus the final refinement's share (15 % of 20 x 61).
    throws, polished = r.params["throws"], r.params["polish_evaluations"]
    assert 0 < polished <= int(0.15 * 20 * 61)
    assert 20 * 61 + 8 * throws + polished <= r.evaluations <= 20 * 61 + 9 * throws + polished
    assert r.breakdown.cost <= r.params["cost_before_polish"]


def test_evaluation_budget_stops_the_run():
    w = World(3, (0.0, 0.0, 0.0), (30.0, 30.0, 30.0), (Sphere((15.0, 15.0, 15.0), 5.0),))
    p = problem_for(w, (2.0, 2.0, 2.0), (28.0, 28.0, 28.0))
    from uavpath_mission.planning.boa import BoaPlanner
    from uavpath_mission.planning.problem import Termination

    r = BoaPlanner.from_settings(population=20, n_points=3).solve(
        p, Termination(max_iters=10_000, max_evaluations=2_000), np.random.default_rng(1))
    assert 2_000 <= r.evaluations <= 2_000 + 20 + 9 * 20
    assert r.iterations < 10_000 and len(r.history) == r.iterations


def test_operational_range_shorter_than_any_path_is_infeasible():
    r = run(problem_for(open_world(), (5.0, 5.0, 5.0), (45.0, 45.0, 5.0), op_range_m=30.0))
    assert r.status is PlanStatus.INFEASIBLE
    assert r.breakdown.op_excess_m > 0


def test_start_on_the_ground_gets_a_vertical_take_off_leg():
    w = World(3, (0.0, 0.0, 0.0), (50.0, 50.0, 50.0), (), Terrain((Peak(10.0, (40.0, 40.0)),)))
    p = problem_for(w, (5.0, 5.0, 0.0), (45.0, 45.0, 30.0))
    assert p.head.shape == (2, 3) and p.tail.shape == (1, 3)
    assert p.head[1][:2].tolist() == [5.0, 5.0] and p.head[1][2] > 1.0
    airborne = problem_for(w, (5.0, 5.0, 10.0), (45.0, 45.0, 30.0))
    assert airborne.head.shape == (1, 3)


def test_take_off_climb_above_the_bounds_is_bad_input():
    w = World(3, (0.0, 0.0, 0.0), (50.0, 50.0, 0.5))
    with pytest.raises(InputError, match="start"):
        problem_for(w, (5.0, 5.0, 0.0), (45.0, 45.0, 0.5))


def test_split_long_legs_keeps_the_geometry_and_the_ground_legs():
    path = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 2.0], [30.0, 0.0, 2.0], [30.0, 40.0, 2.0]])
    out = split_long_legs(path, 10.0)
    legs = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert legs.max() <= 10.0 + 1e-12
    assert legs.sum() == pytest.approx(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    assert out[1].tolist() == [0.0, 0.0, 2.0]  # the take-off leg stays one leg
    assert out[-1].tolist() == path[-1].tolist()


def test_a_nan_cost_is_never_called_feasible():
    from uavpath_mission.planning.problem import CostBreakdown

    assert not CostBreakdown(math.nan, math.nan, 0.0, 0, 0.0, 0.0).feasible
    assert CostBreakdown(10.0, 10.0, 0.0, 0, 0.0, 0.0).feasible
