"""APF through the planning contract: the paper's Figs 9 and 10, determinism, bounds, failures."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from uavpath_mission.planning import registry
from uavpath_mission.planning.apf import ApfParams, ApfPlanner
from uavpath_mission.planning.problem import PlanStatus, Termination, make_problem
from uavpath_mission.planning.run import plan
from uavpath_mission.safety.validator import PathLimits, validate_path
from uavpath_mission.scenario.load import load_scenario
from uavpath_mission.world.obstacles import Box, Circle, Sphere
from uavpath_mission.world.world import World

MISSIONS = Path(__file__).parents[2] / "missions"


@pytest.fixture(autouse=True)
def apf_registered(monkeypatch):
    """``plan(..., "apf")`` whether or not the registry line is in yet."""
    monkeypatch.setitem(registry.PLANNER_CLASSES, "apf", ApfPlanner)


def problem_for(world, start, goal, **kw):
    args = dict(margin_m=1.0, min_agl_m=0.0, max_agl_m=100.0, op_range_m=1000.0, w1=3.0, w2=2.0)
    args.update(kw)
    return make_problem(world, start, goal, **args)


def run(problem, seed=1, iterations=100):
    return plan(problem, "apf", seed=seed, iterations=iterations, population=20, n_points=3)


def scenario_run(name):
    sc = load_scenario(MISSIONS / name)
    v = sc.vehicle
    problem = problem_for(sc.world, sc.start, sc.goal, margin_m=v.safety_margin_m, min_agl_m=v.min_agl_m,
                          max_agl_m=v.max_agl_m, op_range_m=v.op_range_m, w1=sc.planner.w1, w2=sc.planner.w2)
    result = plan(problem, "apf", seed=1, iterations=sc.planner.iterations, population=sc.planner.population,
                  n_points=sc.planner.max_waypoints, max_leg_m=v.max_leg_m)
    limits = PathLimits(v.safety_margin_m, v.min_agl_m, v.max_agl_m, v.op_range_m, v.max_leg_m)
    return sc, result, validate_path(result.path, sc.world, limits, sc.start, sc.goal)


def test_open_world_goes_straight_to_the_goal():
    w = World(3, (0.0, 0.0, 0.0), (50.0, 50.0, 50.0))
    start, goal = np.array([5.0, 5.0, 5.0]), np.array([45.0, 40.0, 30.0])
    r = run(problem_for(w, start, goal))
    assert r.status is PlanStatus.EXACT
    assert r.path[0].tolist() == start.tolist() and r.path[-1].tolist() == goal.tolist()
    assert r.breakdown.length_m == pytest.approx(np.linalg.norm(goal - start), rel=1e-6)
    assert len(r.path) == 2  # the straight descent simplifies to one leg
    # A cost history like every planner's: APF has a path only when it stops.
    assert len(r.history) == r.iterations >= 1
    assert np.all(np.isnan(r.history[:-1])) and r.history[-1] == r.breakdown.cost
    assert r.evaluations == pytest.approx(np.linalg.norm(goal - start) / ApfParams().step_m, abs=2)


def test_fig09_reaches_the_goal_on_a_validator_clean_curved_path():
    sc, r, report = scenario_run("fig09_apf_2d.toml")
    assert r.status is PlanStatus.EXACT and r.stuck_at is None
    assert report.ok, report.first()
    assert r.path[-1].tolist() == list(sc.goal)
    assert np.all(r.path[:, 2] == sc.start[2])  # 2-D: the altitude never changes
    straight = np.linalg.norm(np.subtract(sc.goal, sc.start))
    assert straight * 1.03 < r.breakdown.length_m < straight * 1.3  # curved, as in the paper


def test_fig10_gets_stuck_in_front_of_the_trap_circle():
    sc, r, report = scenario_run("fig10_apf_trap_2d.toml")
    assert r.status is PlanStatus.STUCK
    assert not report.ok  # a stuck path does not reach the goal, so it is never exported
    trap = next(o for o in sc.world.obstacles if o.name == "trap")
    assert isinstance(trap, Circle)
    grown = trap.radius_m + sc.vehicle.safety_margin_m
    gap = np.hypot(r.stuck_at[0] - trap.center[0], r.stuck_at[1] - trap.center[1]) - grown
    assert 0.0 < gap < ApfParams().influence_m  # within the trap's reach, outside it
    assert r.path[-1].tolist() == r.stuck_at.tolist()
    start = np.asarray(sc.start)
    # It stopped on the start's side of the trap: closer to the start than the trap is.
    assert np.linalg.norm(r.stuck_at - start) < np.linalg.norm(np.r_[trap.center, start[2]] - start)
    assert r.breakdown.collisions == 0


def test_deterministic_and_the_seed_is_unused():
    w = World(3, (0.0, 0.0, 0.0), (30.0, 30.0, 30.0), (Sphere((15.0, 14.0, 15.0), 4.0),))
    p = problem_for(w, (2.0, 2.0, 2.0), (28.0, 28.0, 28.0))
    a, b, c = run(p, seed=7), run(p, seed=7), run(p, seed=8)
    assert a.path.tobytes() == b.path.tobytes() == c.path.tobytes()
    assert a.history.tobytes() == b.history.tobytes() == c.history.tobytes()
    assert a.evaluations == c.evaluations and a.seed == 7 and c.seed == 8


def test_never_leaves_the_bounds_when_pushed_against_them():
    # The goal sits against the far wall and a box near the start pushes the descent into the floor
    # and the side wall: clamping keeps every step inside.
    w = World(3, (0.0, 0.0, 0.0), (20.0, 20.0, 20.0),
              (Box((3.0, 3.0, 2.0), (6.0, 6.0, 8.0)), Sphere((12.0, 1.0, 1.0), 2.0)))
    r = run(problem_for(w, (1.0, 1.0, 3.0), (19.5, 0.5, 1.5), min_agl_m=0.0))
    assert np.all(r.path >= 0.0) and np.all(r.path <= 20.0)
    flat = World(2, (0.0, 0.0, 10.0), (20.0, 20.0, 10.0), (Circle((10.0, 10.0), 3.0),))
    r2 = run(problem_for(flat, (0.0, 20.0, 10.0), (20.0, 0.0, 10.0)))
    assert np.all(r2.path[:, :2] >= 0.0) and np.all(r2.path[:, :2] <= 20.0)
    assert np.all(r2.path[:, 2] == 10.0)


@pytest.mark.parametrize("case", ["wall", "goal_inside", "tiny_budget", "no_steps"])
def test_impossible_worlds_never_crash_and_are_not_exact(case):
    wall = Box((24.0, -10.0, -10.0), (26.0, 60.0, 60.0), "wall")
    w = World(3, (0.0, 0.0, 0.0), (50.0, 50.0, 50.0), (wall,))
    start, goal = (5.0, 25.0, 10.0), (45.0, 25.0, 10.0)
    if case == "goal_inside":
        w = World(3, (0.0, 0.0, 0.0), (50.0, 50.0, 50.0), (Sphere(goal, 3.0),))
    p = problem_for(w, start, goal)
    if case == "tiny_budget":
        r = ApfPlanner().solve(p, Termination(max_iters=100, max_evaluations=30), np.random.default_rng(0))
        assert r.status is PlanStatus.INFEASIBLE and r.stuck_at is None
        assert r.evaluations <= 30 + 50  # at most one iteration over the budget
    elif case == "no_steps":
        r = ApfPlanner(replace(ApfParams(), max_steps=10)).solve(p, Termination(), np.random.default_rng(0))
        assert r.status is PlanStatus.INFEASIBLE and r.evaluations == 10
    else:
        r = run(p)
        assert r.status is PlanStatus.STUCK
        assert r.stuck_at is not None and np.linalg.norm(r.stuck_at - np.asarray(goal)) > 3.0
    assert r.status is not PlanStatus.EXACT
    assert r.path[0].tolist() == list(start)
    assert np.all(np.isfinite(r.path))


def test_3d_sphere_on_the_line_is_flown_around():
    centre = np.array([25.0, 25.5, 25.0])  # the line y = 25, z = 25 crosses it 0.5 m off centre
    w = World(3, (0.0, 0.0, 0.0), (50.0, 50.0, 50.0), (Sphere(tuple(centre), 5.0),))
    start, goal = np.array([5.0, 25.0, 25.0]), np.array([45.0, 25.0, 25.0])
    assert problem_for(w, start, goal).evaluate(np.array([start, goal])).collisions == 1
    r = run(problem_for(w, start, goal))
    assert r.status is PlanStatus.EXACT
    report = validate_path(r.path, w, PathLimits(1.0, 0.0, 100.0, 1000.0), tuple(start), tuple(goal))
    assert report.ok, report.first()
    closest = min(np.linalg.norm(p - centre) for p in r.path)
    assert closest > 6.0  # kept outside the sphere grown by the 1 m margin
    assert r.breakdown.length_m < 1.3 * np.linalg.norm(goal - start)


def test_take_off_and_landing_legs_frame_the_descent():
    w = World(3, (0.0, 0.0, 0.0), (40.0, 40.0, 30.0), (Sphere((20.0, 23.0, 4.0), 3.0),))
    p = problem_for(w, (2.0, 2.0, 0.0), (38.0, 38.0, 0.0))
    r = run(p)
    assert r.status is PlanStatus.EXACT
    assert r.path[:2].tolist() == p.head.tolist() and r.path[-2:].tolist() == p.tail.tolist()
    report = validate_path(r.path, w, PathLimits(1.0, 0.0, 100.0, 1000.0), (2.0, 2.0, 0.0), (38.0, 38.0, 0.0))
    assert report.ok, report.first()


def test_from_settings_ignores_the_shared_settings():
    a = ApfPlanner.from_settings(population=4, n_points=1)
    b = ApfPlanner.from_settings(population=200, n_points=9)
    assert a.params == b.params == ApfParams()
    assert ApfPlanner.name == "apf" and not ApfPlanner.specs.stochastic
