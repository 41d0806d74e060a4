"""Cost per evaluation as the obstacles grow (10 to 10 000) and the path gets more points (2 to 50).

    python benchmarks/scaling.py [--repeats 5] [--quick]

Writes ``benchmarks/results/scaling.md`` and ``benchmarks/results/scaling.png``. One thread
(``numba.set_num_threads(1)``), one ``batch_cost`` call over P paths per timing, median of
``--repeats``; every row is timed with the kernel as shipped (grid where
``broad_phase_pays``) and with every solid tested, side by side in one process, and both give
bit-identical costs (checked).

The workload (also used by ``kernel_throughput.py``):

World: a 100 m cube, flat and ground check off, with ``n`` spheres at uniform random centres
whose radius ``30 / n**(1/3)`` m holds the total sphere volume at 11.3 % of the cube for every
``n`` (as ``broad_phase.py`` does): the density a planner meets stays the same while the count
grows, so the cost of one evaluation shows what the count alone costs. (Fixed-size spheres in a
fixed world would fill it: 10 000 spheres of 3 m radius are 113 % of the cube.)

Paths: what a planner's population looks like mid-search, ``P`` paths from (5, 5, 5) to
(95, 95, 95) whose ``K`` intermediate points are the straight line's plus uniform jitter of
+-20 m on each axis, clipped to the cube. They cross the whole cube, so they pass near and
through spheres: the tables give the solids entered per path.

A second workload, the **growing map**, keeps what a path meets the same and lets only the count
grow: the spheres keep the 10-sphere radius (13.9 m) and the density (11.3 % of the volume),
and the cube grows with the count (side ``100 (n / 10)**(1/3)`` m: 464 m for 1000 spheres), as a
bigger map of the same kind of clutter would. The same paths cross its central 100 m cube. The
first workload adds finer clutter as it adds obstacles (at 1000 spheres a path enters ~13x as
many, and the spheres near it grow as ``n**(1/3)``), so its per-leg cost cannot stay flat
whatever the broad phase; this one shows what the count alone costs. With so few spheres near a
path, one random world says little, so each count is timed on ``MAP_WORLDS`` worlds and the
mean cost over them is reported.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import time
from pathlib import Path

import numba
import numpy as np

from uavpath_mission.core.arrays import N_TERMS, TERM_SOLID_COUNT, CostParams
from uavpath_mission.core.cost import batch_cost, batch_terms
from uavpath_mission.world.broadphase import broad_phase_pays, with_broad_phase
from uavpath_mission.world.obstacles import Sphere
from uavpath_mission.world.world import World

SIDE_M = 100.0
START = np.array([5.0, 5.0, 5.0])
GOAL = np.array([95.0, 95.0, 95.0])
JITTER_M = 20.0
PARAMS = CostParams(3.0, 2.0, 1e9)


def sphere_radius_m(n: int) -> float:
    return 30.0 / n ** (1.0 / 3.0)


def sphere_world(n: int, seed: int = 1):
    """Compiled arrays of ``n`` spheres in the cube (no grid; terrain check off)."""
    rng = np.random.default_rng(seed)
    r = sphere_radius_m(n)
    spheres = tuple(Sphere(tuple(rng.uniform(0.0, SIDE_M, 3)), r) for _ in range(n))
    world = World(3, (0.0, 0.0, 0.0), (SIDE_M, SIDE_M, SIDE_M), spheres)
    return world, world.compile(0.0)._replace(terrain_on=0.0)


MAP_COUNTS = (10, 100, 1000, 10000)
MAP_WORLDS = 5


def map_side_m(n: int) -> float:
    return SIDE_M * (n / MAP_COUNTS[0]) ** (1.0 / 3.0)


def map_world(n: int, seed: int):
    """The growing map: ``n`` spheres of the 10-sphere radius in a cube of ``map_side_m(n)``."""
    rng = np.random.default_rng(seed)
    side, r = map_side_m(n), sphere_radius_m(MAP_COUNTS[0])
    spheres = tuple(Sphere(tuple(rng.uniform(0.0, side, 3)), r) for _ in range(n))
    return World(3, (0.0, 0.0, 0.0), (side, side, side), spheres).compile(0.0)._replace(terrain_on=0.0)


def corridor_paths(n_paths: int, k: int, seed: int = 2) -> np.ndarray:
    """(P, K + 2, 3) start, K jittered intermediate points, goal."""
    rng = np.random.default_rng(seed)
    t = np.arange(1, k + 1) / (k + 1.0)
    line = START + t[:, None] * (GOAL - START)
    inner = np.clip(line[None] + rng.uniform(-JITTER_M, JITTER_M, (n_paths, k, 3)), 0.0, SIDE_M)
    ends = np.broadcast_to(START, (n_paths, 1, 3)), np.broadcast_to(GOAL, (n_paths, 1, 3))
    return np.ascontiguousarray(np.concatenate([ends[0], inner, ends[1]], axis=1))


def median_s(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_lines() -> list[str]:
    load = " ".join(f"{v:.2f}" for v in os.getloadavg())
    return [
        f"- date: {datetime.datetime.now().isoformat(timespec='seconds')}",
        (f"- machine: {platform.machine()} ({cpu_model()}), {os.cpu_count()} cores, "
         f"Numba threads available: {numba.config.NUMBA_NUM_THREADS}"),
        f"- python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}",
        f"- load average (1, 5, 15 min) at the start: {load}",
    ]


def load_line() -> str:
    return "- load average at the end: " + " ".join(f"{v:.2f}" for v in os.getloadavg())


OBSTACLES = (10, 30, 100, 300, 1000, 3000, 10000)
POINTS = (2, 5, 10, 20, 50)
RESULTS = Path(__file__).resolve().parent / "results"


def _time_row(n: int, k: int, repeats: int) -> dict:
    _, plain = sphere_world(n)
    shipped = with_broad_phase(plain, 3) if broad_phase_pays(plain) else plain
    gridded = shipped if shipped is not plain else with_broad_phase(plain, 3)
    n_paths = 200 if n * k <= 20000 else 50
    paths = corridor_paths(n_paths, k)
    out = {name: np.empty(n_paths) for name in ("shipped", "plain", "grid")}
    arrays = {"shipped": shipped, "plain": plain, "grid": gridded}
    row = {"n": n, "k": k, "paths": n_paths}
    for name, a in arrays.items():
        row[name] = median_s(lambda a=a, o=out[name]: batch_cost(paths, a, PARAMS, o), repeats) / n_paths * 1e6
    assert np.array_equal(out["plain"], out["grid"]) and np.array_equal(out["plain"], out["shipped"]), (n, k)
    terms = np.empty((n_paths, N_TERMS))
    batch_terms(paths, plain, PARAMS, terms)
    row["entered"] = float(terms[:, TERM_SOLID_COUNT].mean())
    row["grid_n"] = "x".join(str(v) for v in gridded.grid_n) if shipped is gridded else "none"
    return row


def _map_rows(k: int, repeats: int) -> list[dict]:
    """The growing map at K inner points: per count, the mean over the worlds of the shipped
    kernel's µs per path (each the median of ``repeats``), timed world by world in turn."""
    paths0 = corridor_paths(200, k)
    rows = []
    for n in MAP_COUNTS:
        paths = np.ascontiguousarray(paths0 + 0.5 * (map_side_m(n) - SIDE_M))
        times, entered, grid = [], [], "none"
        for seed in range(1, MAP_WORLDS + 1):
            plain = map_world(n, seed)
            shipped = with_broad_phase(plain, 3) if broad_phase_pays(plain) else plain
            out, ref = np.empty(len(paths)), np.empty(len(paths))
            times.append(median_s(lambda: batch_cost(paths, shipped, PARAMS, out), repeats) / len(paths) * 1e6)
            batch_cost(paths, plain, PARAMS, ref)
            assert np.array_equal(out, ref), (n, k, seed)
            terms = np.empty((len(paths), N_TERMS))
            batch_terms(paths, plain, PARAMS, terms)
            entered.append(float(terms[:, TERM_SOLID_COUNT].mean()))
            if shipped is not plain:
                grid = f"{'x'.join(str(v) for v in shipped.grid_n)} of {shipped.grid_cell_m[0]:.0f} m"
        rows.append({"n": n, "k": k, "shipped": statistics.fmean(times), "entered": statistics.fmean(entered),
                     "spread": (min(times), max(times)), "grid_n": grid})
    return rows


def _plot(rows: list[dict], map_rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_map) = plt.subplots(1, 2, figsize=(13.0, 5.0), sharey=True)
    for k in sorted({r["k"] for r in rows}):
        sel = [r for r in rows if r["k"] == k]
        line, = ax.plot([r["n"] for r in sel], [r["shipped"] for r in sel], "o-", label=f"K = {k}, as shipped")
        ax.plot([r["n"] for r in sel], [r["plain"] for r in sel], "--", color=line.get_color(), alpha=0.5)
        sel = [r for r in map_rows if r["k"] == k]
        ax_map.plot([r["n"] for r in sel], [r["shipped"] for r in sel], "o-", color=line.get_color(),
                    label=f"K = {k}, as shipped")
    ax.set_xlabel("spheres in the 100 m cube (11.3 % of its volume)")
    ax.set_ylabel("µs per path evaluation (1 thread)")
    ax.set_title("Finer clutter: solid lines as shipped (grid from 32 solids), dashed every solid tested")
    ax_map.set_xlabel("spheres of 13.9 m at 11.3 % of a cube growing with them (the paths as left)")
    ax_map.set_title("The growing map: what the count alone costs (mean over 5 worlds)")
    for a in (ax, ax_map):
        a.set_xscale("log")
        a.set_yscale("log")
        a.title.set_fontsize(9)
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="fewer rows, for a smoke run")
    args = ap.parse_args()
    numba.set_num_threads(1)
    obstacles = (10, 100, 1000) if args.quick else OBSTACLES
    points = (2, 10) if args.quick else POINTS
    lines = ["# Cost per evaluation vs obstacles and path points", "", *machine_lines(), ""]
    rows = [_time_row(n, k, args.repeats) for k in points for n in obstacles]
    base = {r["k"]: r["shipped"] for r in rows if r["n"] == obstacles[0]}
    lines += [
        (f"One thread, median of {args.repeats} `batch_cost` calls over P paths (200, or 50 for the largest "
         "rows), in µs per path; costs bit-identical in all three columns. `shipped` is the kernel as "
         "`make_problem` builds it (grid from 32 solids); `all solids` tests every solid; `grid` "
         f"always uses the grid. `vs {obstacles[0]}` is `shipped` over the {obstacles[0]}-sphere row "
         "of the same K. Workload: see the module docstring of `benchmarks/scaling.py`."),
        "",
        ("| K (inner points) | spheres | radius (m) | entered per path | grid cells | shipped | all solids | grid "
         f"| vs {obstacles[0]} | shipped per leg (ns) |"),
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['k']} | {r['n']} | {sphere_radius_m(r['n']):.2f} | {r['entered']:.2f} | {r['grid_n']} "
                     f"| {r['shipped']:.2f} | {r['plain']:.2f} | {r['grid']:.2f} | {r['shipped'] / base[r['k']]:.2f} "
                     f"| {r['shipped'] * 1e3 / (r['k'] + 1):.0f} |")
    map_rows = [r for k in points for r in _map_rows(k, args.repeats)]
    map_base = {r["k"]: r["shipped"] for r in map_rows if r["n"] == MAP_COUNTS[0]}
    lines += [
        "", "## The growing map", "",
        (f"Spheres of {sphere_radius_m(MAP_COUNTS[0]):.2f} m at 11.3 % of the volume, the cube growing with "
         f"the count, the same paths across its central 100 m (module docstring). Mean over {MAP_WORLDS} random "
         "worlds of the shipped kernel's µs per path (the fastest and slowest world in brackets); costs "
         f"bit-identical to testing every solid (checked). `vs {MAP_COUNTS[0]}` is over the "
         f"{MAP_COUNTS[0]}-sphere row of the same K."),
        "",
        "| K (inner points) | spheres | cube side (m) | entered per path | grid | shipped | vs 10 | shipped per leg (ns) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in map_rows:
        lo, hi = r["spread"]
        lines.append(f"| {r['k']} | {r['n']} | {map_side_m(r['n']):.0f} | {r['entered']:.2f} | {r['grid_n']} "
                     f"| {r['shipped']:.2f} [{lo:.2f}, {hi:.2f}] | {r['shipped'] / map_base[r['k']]:.2f} "
                     f"| {r['shipped'] * 1e3 / (r['k'] + 1):.0f} |")
    lines += ["", load_line(), "", "![cost per evaluation](scaling.png)", ""]
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "scaling.md").write_text("\n".join(lines))
    _plot(rows, map_rows, RESULTS / "scaling.png")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
