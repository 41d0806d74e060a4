"""Why no planner meets 1 % on fig08: the two corridors, measured exactly.

    python benchmarks/fig08_corridors.py [--routes 200]

1. The exact shortest path (tangent graph) and the exact shortest path once the 2.6 m passage
   between the circles at (6, 20) and (14, 27) is closed by an extra disc: the best any path in
   the other corridors can do.
2. Which corridor the decomposition's seed routes (``planning.seeding.graph_route_seeds``: any-angle
   trees through random via cells) take, at levels 2 to 4, over ``--routes`` random routes, by
   where they cross y = 23.5 m.
3. The best five-point path through the passage we can find: the level-4 seed routes that take
   it, each refined for 100 000 candidates (``planning.polish``), against the exact optimum.
"""

from __future__ import annotations

import argparse
import collections
from pathlib import Path

import numpy as np

from uavpath_mission.cli.study import problem_of
from uavpath_mission.planning.optimum.tangent2d import shortest_path_2d
from uavpath_mission.planning.polish import polish
from uavpath_mission.planning.seeding import graph_route_seeds, route_trees
from uavpath_mission.scenario.load import parse_scenario
from uavpath_mission.world.decomposition import decompose

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "missions" / "fig08_circles_2d.toml"
# Covers the passage (x 9.5-13.5 m at y 20-27 m) and nothing else the optimum could use.
BLOCKER = '\n[[obstacles]]\ntype = "circle"\ncenter = [9.8, 23.5]\nradius_m = 2.5\n'
Y_CROSS_M = 23.5


def crossing_x(path: np.ndarray) -> float:
    for a, b in zip(path[:-1], path[1:]):
        if (a[1] - Y_CROSS_M) * (b[1] - Y_CROSS_M) <= 0 and a[1] != b[1]:
            return float(a[0] + (Y_CROSS_M - a[1]) / (b[1] - a[1]) * (b[0] - a[0]))
    return float("nan")


def corridor(path: np.ndarray) -> str:
    x = crossing_x(path)
    return "passage" if 7.5 < x < 11.5 else "west of (6, 20)" if x < 7.5 else "east of (20, 20)"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--routes", type=int, default=200)
    args = ap.parse_args()
    text = SCENARIO.read_text()
    sc = parse_scenario(text, str(SCENARIO))
    best = shortest_path_2d(sc.world, sc.start, sc.goal, sc.vehicle.safety_margin_m)
    closed = parse_scenario(text + BLOCKER, "fig08 with the passage closed")
    other = shortest_path_2d(closed.world, closed.start, closed.goal, closed.vehicle.safety_margin_m)
    print(f"exact optimum {best.length_m:.3f} m, through the {corridor(np.asarray(best.path))}")
    print(f"exact optimum with the passage closed {other.length_m:.3f} m "
          f"(+{100 * (other.length_m / best.length_m - 1):.2f} %), {corridor(np.asarray(other.path))}")
    problem = problem_of(sc, sc.planner)
    for level in (2, 3, 4):
        dec = decompose(problem.world, problem.arrays, shape="square", level=level)
        trees = route_trees(dec, problem.departure, problem.arrival, problem.arrays)
        routes = graph_route_seeds(trees, problem.arrays, problem.lo, problem.hi, args.routes,
                                   sc.planner.max_waypoints, np.random.default_rng(0))
        counts = collections.Counter(
            corridor(np.vstack([problem.departure, r, problem.arrival])) for r in routes)
        print(f"level {level} seed routes: " + ", ".join(f"{k} {v}/{args.routes}" for k, v in sorted(counts.items())))
    through = [r for r in routes if corridor(np.vstack([problem.departure, r, problem.arrival])) == "passage"]
    refined = [polish(problem, problem.full_path(r), 100_000, np.random.default_rng(i))[0]
               for i, r in enumerate(through[:10])]
    lengths = [problem.evaluate(p).length_m for p in refined if problem.evaluate(p).feasible]
    if lengths:
        print(f"best {sc.planner.max_waypoints}-point path through the passage after 100 000 refinement candidates: "
              f"{min(lengths):.3f} m (+{100 * (min(lengths) / best.length_m - 1):.2f} %), from {len(lengths)} seed routes")


if __name__ == "__main__":
    main()
