"""Cost per path with and without the kernel's broad-phase grid, side by side in one process.

    python benchmarks/broad_phase.py [--threads 1] [--repeats 7] [--sides]

Random spheres (10 to 10 000, total volume held near 11 % of a 100 m cube) and the shipped
fig12 terrain scenario; 200 random 8-point paths; the median of ``--repeats`` timings of one
``batch_cost`` call. Both arrays give bit-identical costs (checked here too). ``--sides`` also
times the grid at 0.5x to 4x the cell side ``cell_side_m`` picks, on ``scaling.py``'s corridor
paths (K = 8), to show where the choice sits.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numba
import numpy as np

from uavpath_mission.cli.study import problem_of
from uavpath_mission.core.arrays import CostParams
from uavpath_mission.core.cost import batch_cost
from uavpath_mission.scenario.load import load_scenario
from uavpath_mission.world.broadphase import cell_side_m, with_broad_phase
from uavpath_mission.world.obstacles import Sphere
from uavpath_mission.world.world import World

ROOT = Path(__file__).resolve().parents[1]


def _median_us(paths, arrays, params, repeats) -> float:
    out = np.empty(paths.shape[0])
    batch_cost(paths, arrays, params, out)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        batch_cost(paths, arrays, params, out)
        times.append(time.perf_counter() - t)
    return statistics.median(times) / paths.shape[0] * 1e6


def _row(name, paths, gridded, params, repeats) -> str:
    plain = gridded._replace(grid_n=np.zeros(3, dtype=np.int64))
    a, b = np.empty(paths.shape[0]), np.empty(paths.shape[0])
    batch_cost(paths, gridded, params, a)
    batch_cost(paths, plain, params, b)
    assert np.array_equal(a, b), name
    g = _median_us(paths, gridded, params, repeats)
    p = _median_us(paths, plain, params, repeats)
    n = "x".join(str(v) for v in gridded.grid_n)
    return f"| {name} | {n} | {g:.1f} | {p:.1f} | {p / g:.2f} |"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--sides", action="store_true")
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    rng = np.random.default_rng(1)
    params = CostParams(3.0, 2.0, 1e9)
    print(f"{args.threads} thread(s), median of {args.repeats}")
    print("| world | grid | us/path, grid | us/path, all solids | speed-up |\n|---|---|---|---|---|")
    for n in (10, 30, 100, 300, 1000, 2000, 4000, 10000):
        radius_m = 30.0 / n ** (1 / 3)
        spheres = tuple(Sphere(tuple(rng.uniform(0, 100, 3)), float(radius_m)) for _ in range(n))
        arrays = World(3, (0, 0, 0), (100, 100, 100), spheres).compile(0.0)._replace(terrain_on=0.0)
        paths = rng.uniform(0, 100, (200, 8, 3))
        print(_row(f"{n} spheres", paths, with_broad_phase(arrays, 3), params, args.repeats))
    sc = load_scenario(ROOT / "missions" / "fig12_terrain_3d.toml")
    problem = problem_of(sc, sc.planner)
    paths = rng.uniform(problem.lo, problem.hi, (200, 8, 3))
    gridded = with_broad_phase(problem.arrays, 3)
    print(_row("fig12 (hills)", paths, gridded, problem.params, args.repeats))
    if args.sides:
        _sides(args.repeats)


def _sides(repeats: int) -> None:
    from scaling import PARAMS, corridor_paths, sphere_world

    factors = (0.5, 0.75, 1.0, 1.5, 2.0, 4.0)
    paths = corridor_paths(200, 8)
    print("\n| spheres | chosen side (m) | " + " | ".join(f"{f}x" for f in factors) + " |")
    print("|---|---|" + "---|" * len(factors))
    for n in (100, 1000, 10000):
        _, arrays = sphere_world(n)
        side = cell_side_m(arrays, 3)
        cells = [_median_us(paths, with_broad_phase(arrays, 3, side_m=f * side), PARAMS, repeats) for f in factors]
        print(f"| {n} | {side:.1f} | " + " | ".join(f"{c:.2f}" for c in cells) + " |")


if __name__ == "__main__":
    main()
