"""Cost-kernel throughput against its NumPy twin, on one thread and on every core, and against
the arithmetic limit of the core.

    python benchmarks/kernel_throughput.py [--repeats 9] [--paths 200]

Writes ``benchmarks/results/kernel_throughput.md`` (``kernel_throughput_<P>.md`` for another
``--paths``: one ``batch_cost`` call over P paths per timing, so P sets how much work each
parallel region gets; a planner's call is its population, 50 by default). Workload: ``scaling.py``'s (spheres at
11.3 % of a 100 m cube, P = 200 paths of K = 8 jittered inner points from corner to corner,
9 legs each). Every timing is the median of ``--repeats`` calls, the 1-thread and all-thread
calls interleaved in one process so that a change in the machine's load hits both alike.

* ``twin``: ``tests/reference.py``'s ``path_cost`` (vectorised over the obstacles with NumPy),
  one path at a time, on the first 20 paths; the kernel's costs agree with it to 1e-9.
* ``kernel, all solids``: ``batch_cost`` with no grid, so it does the twin's work: every
  segment against every sphere. A "test" is one (segment, sphere) pair.
* ``kernel, shipped``: ``batch_cost`` on the world as ``make_problem`` builds it (the grid from
  32 solids), which does fewer tests for the same costs, bit for bit.

The arithmetic limit: the sphere test that rejects a sphere (nearly every pair) needs 20
floating-point operations: ``f = p0 - c`` (3), ``b = 2 f.d`` (6), ``c = f.f - r^2`` (7),
``b^2 - 4 a c`` with ``4 a`` kept per segment (3 + 1 compare, counted as 4). The core's rate
for such code is measured here, by a Numba loop of the same flags (``fastmath`` off, so no fused
multiply-add) that evaluates a 16-step Horner polynomial (16 multiplies and 16 adds) on 4096
doubles kept in L1; LLVM vectorises it. Limit = rate / 20 tests per second.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numba
import numpy as np
from scaling import PARAMS, corridor_paths, load_line, machine_lines, median_s, sphere_world

from uavpath_mission.core._jit import kernel
from uavpath_mission.core.cost import batch_cost
from uavpath_mission.world.broadphase import broad_phase_pays, with_broad_phase

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import reference  # the NumPy twins live with the tests

RESULTS = Path(__file__).resolve().parent / "results"
FLOPS_PER_TEST = 20
POLY_STEPS = 16  # multiply + add each
K = 8
N_PATHS = 200
TWIN_PATHS = 20


@kernel
def _horner(x, out, reps):
    """``reps`` times: out[i] = a 16-step Horner polynomial of x[i] (32 flops per element)."""
    for _ in range(reps):
        for i in range(x.shape[0]):
            v = x[i]
            y = v * 0.5 + 0.25
            y = y * v + 0.125
            y = y * v + 0.0625
            y = y * v + 0.03125
            y = y * v + 0.5
            y = y * v + 0.25
            y = y * v + 0.125
            y = y * v + 0.0625
            y = y * v + 0.03125
            y = y * v + 0.5
            y = y * v + 0.25
            y = y * v + 0.125
            y = y * v + 0.0625
            y = y * v + 0.03125
            y = y * v + 0.5
            y = y * v + 0.25
            out[i] = y


def core_flop_rate(repeats: int) -> float:
    """Measured flop/s of one core on vectorised multiply-add code (no FMA contraction)."""
    numba.set_num_threads(1)
    x = np.random.default_rng(0).uniform(0.5, 1.0, 4096)
    out = np.empty_like(x)
    reps = 2000
    s = median_s(lambda: _horner(x, out, reps), repeats)
    return 2 * POLY_STEPS * x.size * reps / s


def _interleaved(fn, threads: tuple[int, ...], repeats: int) -> dict[int, float]:
    """Median seconds of ``fn()`` at each thread count, the counts taking turns."""
    times: dict[int, list[float]] = {t: [] for t in threads}
    for t in threads:
        numba.set_num_threads(t)
        fn()
    for _ in range(repeats):
        for t in threads:
            numba.set_num_threads(t)
            start = time.perf_counter()
            fn()
            times[t].append(time.perf_counter() - start)
    numba.set_num_threads(threads[0])
    return {t: statistics.median(v) for t, v in times.items()}


def _twin_s_per_path(paths, arrays, repeats: int) -> tuple[float, np.ndarray]:
    sub = paths[:TWIN_PATHS]
    costs = np.array([reference.path_cost(p, arrays, PARAMS) for p in sub])
    s = median_s(lambda: [reference.path_cost(p, arrays, PARAMS) for p in sub], max(3, repeats // 3))
    return s / sub.shape[0], costs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--paths", type=int, default=N_PATHS, help="paths per batch_cost call")
    args = ap.parse_args()
    n_paths = args.paths
    cores = numba.config.NUMBA_NUM_THREADS
    threads = (1, cores)
    rate = core_flop_rate(args.repeats)
    limit_tests = rate / FLOPS_PER_TEST
    paths = corridor_paths(n_paths, K)
    legs = paths.shape[1] - 1
    lines = ["# Cost-kernel throughput", "", *machine_lines(), ""]
    lines += [
        (f"Core rate measured by a vectorised multiply-add loop in Numba (`fastmath` off): "
         f"**{rate / 1e9:.1f} Gflop/s** on one core. A sphere test that rejects costs {FLOPS_PER_TEST} "
         f"flops, so the arithmetic limit is **{limit_tests / 1e9:.2f} G tests/s per core**."),
        "",
        (f"Workload: {n_paths} paths of K = {K} inner points ({legs} legs), spheres at 11.3 % of a 100 m "
         f"cube (see `benchmarks/scaling.py`); median of {args.repeats}; twin on {TWIN_PATHS} paths."),
        "",
        ("| spheres | twin µs/path | **all solids**: 1 thread µs/path | paths/s | vs twin | tests/s "
         f"| of the limit | {cores} threads µs/path | {cores}-thread speed-up | **shipped**: 1 thread µs/path "
         f"| paths/s | vs twin | {cores} threads µs/path | {cores}-thread speed-up |"),
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n in (10, 100, 1000):
        _, plain = sphere_world(n)
        shipped = with_broad_phase(plain, 3) if broad_phase_pays(plain) else plain
        twin_s, twin_costs = _twin_s_per_path(paths, plain, args.repeats)
        out = np.empty(n_paths)
        batch_cost(paths, plain, PARAMS, out)
        np.testing.assert_allclose(out[:TWIN_PATHS], twin_costs, rtol=1e-9, atol=1e-9)
        check = np.empty(n_paths)
        batch_cost(paths, shipped, PARAMS, check)
        assert np.array_equal(out, check)
        t_plain = _interleaved(lambda a=plain, o=out: batch_cost(paths, a, PARAMS, o), threads, args.repeats)
        t_ship = _interleaved(lambda a=shipped, o=out: batch_cost(paths, a, PARAMS, o), threads, args.repeats)
        p1, pn = t_plain[1] / n_paths, t_plain[cores] / n_paths
        s1, sn = t_ship[1] / n_paths, t_ship[cores] / n_paths
        tests_per_s = legs * n / p1
        lines.append(
            f"| {n} | {twin_s * 1e6:.0f} | {p1 * 1e6:.2f} | {1 / p1:,.0f} | {twin_s / p1:.0f}x "
            f"| {tests_per_s / 1e9:.2f} G | {tests_per_s / limit_tests:.0%} | {pn * 1e6:.2f} | {p1 / pn:.2f}x "
            f"| {s1 * 1e6:.2f} | {1 / s1:,.0f} | {twin_s / s1:.0f}x | {sn * 1e6:.2f} | {s1 / sn:.2f}x |")
    lines += ["", load_line(), ""]
    RESULTS.mkdir(exist_ok=True)
    name = "kernel_throughput.md" if n_paths == N_PATHS else f"kernel_throughput_{n_paths}.md"
    (RESULTS / name).write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
