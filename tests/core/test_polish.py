"""The final refinement against the one polyline optimum known in closed form."""

import math

import numpy as np
import pytest
from worlds import problem_for

from uavpath_mission.core.polish import polish_path
from uavpath_mission.world.obstacles import Circle
from uavpath_mission.world.world import World

ALT = 10.0
D = 10.0  # start and goal this far either side of the disc's centre


def disc_problem(radius_m=5.0, margin_m=0.5):
    world = World(2, (-15.0, -15.0, ALT), (15.0, 15.0, ALT), (Circle((0.0, 0.0), radius_m),), altitude_m=ALT)
    return problem_for(world, (-D, 0.0, ALT), (D, 0.0, ALT), margin_m=margin_m)


def best_polyline_m(r, k):
    """Shortest start -> k points -> goal around a disc of radius r, S and G at distance D.

    The legs are tangent to the disc: the tangents from S and G, then k - 1 edges of a
    circumscribed polygon sharing the wrapped angle phi equally (tan is convex), so the length
    is 2 sqrt(D^2 - r^2) + 2 k r tan(phi / (2 k)).
    """
    phi = math.pi - 2.0 * math.acos(r / D)
    return 2.0 * math.sqrt(D * D - r * r) + 2.0 * k * r * math.tan(phi / (2.0 * k))


def arc_path(k, radius_m):
    theta = np.linspace(math.pi, 0.0, k + 2)[1:-1]
    inner = np.column_stack([radius_m * np.cos(theta), radius_m * np.sin(theta), np.full(k, ALT)])
    return np.ascontiguousarray(np.vstack([[-D, 0.0, ALT], inner, [D, 0.0, ALT]]))


def polish(p, path, evals, seed=1):
    n, length = polish_path(path, 1, path.shape[0] - 1, 2, 3.0, 0.05, p.lo, p.hi, p.arrays,
                            p.params.op_range_m, evals, np.random.default_rng(seed))
    return n, length


# Within 2e-5 for one and three points; five points (ten coordinates, six legs touching the
# disc) converge more slowly: within 0.2 % after 20 000 candidates.
@pytest.mark.parametrize("k, rel", [(1, 2e-5), (3, 2e-5), (5, 2e-3)])
def test_reaches_the_best_polyline_around_a_disc(k, rel):
    p = disc_problem()
    r = float(p.arrays.cylinders[0, 2])
    path = arc_path(k, 9.0)
    start_m = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    n, length = polish(p, path, 20_000)
    assert p.evaluate(path).feasible
    assert length == pytest.approx(float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()), abs=1e-12)
    assert length < start_m
    assert best_polyline_m(r, k) - 1e-9 <= length <= best_polyline_m(r, k) * (1 + rel)
    assert np.all(path[:, 2] == ALT) and path[0].tolist() == [-D, 0.0, ALT] and path[-1].tolist() == [D, 0.0, ALT]


def test_same_seed_same_path_and_the_budget_is_kept():
    p = disc_problem()
    a, b = arc_path(3, 9.0), arc_path(3, 9.0)
    na, _ = polish(p, a, 500, seed=7)
    nb, _ = polish(p, b, 500, seed=7)
    assert na == nb <= 500 and np.array_equal(a, b)


def test_a_colliding_path_is_left_alone():
    p = disc_problem()
    path = arc_path(3, 4.0)  # inside the disc
    before = path.copy()
    n, _ = polish(p, path, 1000)
    assert n == 1 and np.array_equal(path, before)
