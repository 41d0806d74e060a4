"""Seed routes: clear, k points, and on every side of the obstacles, narrow passages included."""

import numpy as np
from worlds import MISSIONS

from uavpath_mission.cli.study import problem_of
from uavpath_mission.core.cost import segment_collision
from uavpath_mission.planning.optimum.tangent2d import shortest_path_2d
from uavpath_mission.planning.seeding import graph_route_seeds
from uavpath_mission.scenario.load import load_scenario

FIG08 = next(m for m in MISSIONS if m.name.startswith("fig08"))


def crossing_x(path, y):
    for a, b in zip(path[:-1], path[1:]):
        if (a[1] - y) * (b[1] - y) <= 0 and a[1] != b[1]:
            return a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0])
    raise AssertionError("the route never crosses y")


def test_fig08_routes_are_clear_and_some_take_the_optimums_passage():
    sc = load_scenario(FIG08)
    p = problem_of(sc, sc.planner)
    routes = graph_route_seeds(p.route_trees, p.arrays, p.lo, p.hi, 60, 5, np.random.default_rng(3))
    assert routes.shape == (60, 5, 3)
    best = shortest_path_2d(sc.world, sc.start, sc.goal, sc.vehicle.safety_margin_m)
    # The exact optimum threads the 2.6 m gap between the discs at (6, 20) and (14, 27).
    gap_x = crossing_x(np.asarray(best.path), 23.5)
    assert 8.0 < gap_x < 11.0
    sides = []
    for r in routes:
        full = p.full_path(r)
        assert all(segment_collision(a, b, p.arrays, False)[1] == 0 for a, b in zip(full[:-1], full[1:]))
        sides.append(crossing_x(full, 23.5))
    sides = np.array(sides)
    through = np.count_nonzero(np.abs(sides - gap_x) < 1.5)
    assert 0 < through < len(routes)  # the passage, and other corridors as well
