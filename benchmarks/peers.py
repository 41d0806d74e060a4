"""Peers on the shipped 3-D scenarios, side by side in one run: writes ``benchmarks/results/peers.md``.

    .venv/bin/python benchmarks/peers.py [--seeds 10] [--budgets 0.002,0.005,0.01,0.02,0.05,0.1,0.2,0.5,1,2,5]
        [--threads 1,2] [--pso-seeds 10] [--pyswarms-init ours,uniform] [--skip-ompl] [--skip-pyswarms]
        [--out benchmarks/results/peers.md]

Neither peer is a dependency of the project; install them by hand (``pip install ompl pyswarms``).
A peer whose package is missing is skipped with a message, and the report says so.

**A. Time to gap: OMPL's BIT* and Informed RRT* against boa, pso and aco.** OMPL plans in a
``RealVectorStateSpace`` over the scenario's bounds from the departure to the arrival (the ends
of ``make_problem``: the top of the vertical take-off climb and the goal), with a state validity
checker and a motion validator that both call *our* cost kernel (``core.cost.path_terms_into``)
on the segment, exactly as the 3-D reference's checker does (``planning/optimum/lattice3d.py``):
a point or segment is valid when it enters no grown solid and keeps the kernel's ground band.
That is the feasibility our planners optimise for (``PlanStatus.EXACT``). The objective is path
length; each run gets a wall budget B: ``solve(0.8 B)``, then OMPL's ``simplifySolution(0.2 B)``.
Our planners get an evaluation budget sized to B from a per-planner timing fit, refitted from the
timed runs after every seed (their schedules
count towards a budget, not towards open-ended time). For everyone the x-axis is the *measured*
wall time of the call (setup included, validation excluded), and every final path, OMPL's
included, is re-checked by ``safety.validator.validate_path``; the gap is of its length to the
reference (``cli.study.reference_of``, an upper bound in 3-D, so a gap can be negative). A run
that fails the validator, or finds no path, has an infinite gap. The time to reach a gap g is
the median wall time at the first budget whose median gap over the seeds is <= g.

**B. pyswarms' GlobalBestPSO against our PSO at equal evaluations.** pyswarms minimises our cost
through the NumPy twin of the kernels (``tests/reference.py``: ``decode`` and ``path_cost``) on the
same normalised waypoint encoding, with our PSO's constants (w = 0.7298, c1 = c2 = 1.49618,
|v| <= 1, positions clipped to [-1, 1], zero initial velocity) and population, and
``iterations + 1`` of its iterations, so that both spend ``population x (iterations + 1)`` cost
evaluations. ``--pyswarms-init ours`` starts it from our PSO's initial swarm for the same seed;
``uniform`` from its own uniform swarm. Reported: time per evaluation, final kernel cost, gap.
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib.metadata as md
import math
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numba
import numpy as np

from uavpath_mission.cli.study import limits_of, problem_of, reference_of
from uavpath_mission.core.arrays import N_TERMS
from uavpath_mission.core.cost import path_terms_into
from uavpath_mission.planning.base import Encoding
from uavpath_mission.planning.pso import PsoParams
from uavpath_mission.planning.run import plan
from uavpath_mission.safety.validator import validate_path
from uavpath_mission.scenario.load import MAX_ITERATIONS, load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("fig11_spheres_3d", "fig12_terrain_3d")
OURS = ("boa", "pso", "aco")
OMPL_PLANNERS = ("BITstar", "InformedRRTstar")
GAP_LEVELS = (5.0, 2.0, 1.0, 0.5, 0.25, 0.1, 0.0)
GOAL_LEVELS = (1.0, 0.5)
GOAL_RATIO = 10.0
SOLVE_SHARE = 0.8  # of an OMPL budget; the rest bounds the path simplification

try:
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou
except ImportError as exc:  # pragma: no cover - depends on the machine
    ob = og = ou = None
    OMPL_MISSING = f"OMPL not installed ({exc}); `pip install ompl` to run part A's OMPL peers"
else:
    OMPL_MISSING = ""

try:
    import pyswarms
except ImportError as exc:  # pragma: no cover - depends on the machine
    pyswarms = None
    PYSWARMS_MISSING = f"pyswarms not installed ({exc}); `pip install pyswarms` to run part B"
else:
    PYSWARMS_MISSING = ""


# -- shared -------------------------------------------------------------------------------------

@dataclass
class Case:
    """One shipped scenario: problem (world compiled once), limits, reference."""

    name: str
    scenario: object
    problem: object
    limits: object
    reference_m: float
    reference_method: str

    @classmethod
    def load(cls, name: str) -> Case:
        sc = load_scenario(ROOT / "missions" / f"{name}.toml")
        ref = reference_of(sc)
        return cls(name, sc, problem_of(sc, sc.planner), limits_of(sc), ref.length_m, ref.method)

    def gap(self, path: np.ndarray | None) -> tuple[float, bool, float]:
        """(gap %, validator ok, length) of a full path; an invalid or missing path has gap inf."""
        if path is None:
            return math.inf, False, math.nan
        sc = self.scenario
        report = validate_path(path, sc.world, self.limits, sc.start, sc.goal)
        gap = (report.length_m / self.reference_m - 1.0) * 100.0 if report.ok else math.inf
        return gap, report.ok, report.length_m


@dataclass
class Run:
    peer: str
    scenario: str
    budget: float
    seed: int
    wall_s: float
    gap_pct: float
    valid: bool
    extra: dict = field(default_factory=dict)


def median(xs) -> float:
    xs = list(xs)
    return float(np.median(xs)) if xs else math.nan


def fmt_gap(g: float) -> str:
    return "—" if not math.isfinite(g) else f"{g:.2f} %"


def fmt_s(t: float | None) -> str:
    if t is None or not math.isfinite(t):
        return "—"
    return f"{t * 1e3:.1f} ms" if t < 1.0 else f"{t:.2f} s"


# -- our planners ---------------------------------------------------------------------------------

class OurPeer:
    """One of our planners at a given Numba thread count, on an evaluation budget sized to a wall budget."""

    def __init__(self, algorithm: str, threads: int):
        self.algorithm = algorithm
        self.threads = threads
        self.name = f"{algorithm} ({threads}T)"
        self.fit: dict[str, tuple[float, float]] = {}  # scenario -> (fixed s, s per evaluation)
        self.seen: dict[str, list[tuple[int, float]]] = {}  # scenario -> (evaluations, wall) of the runs

    def _plan(self, case: Case, seed: int, evaluations: int):
        numba.set_num_threads(self.threads)
        cfg = case.scenario.planner
        # A fresh copy of the problem: the free-space decomposition our planners seed from is
        # built again (and paid for) in every run; the compiled world is shared with OMPL.
        problem = replace(case.problem)
        started = time.perf_counter()
        result = plan(problem, self.algorithm, seed=seed, iterations=MAX_ITERATIONS, population=cfg.population,
                      n_points=cfg.max_waypoints, max_leg_m=case.scenario.vehicle.max_leg_m,
                      max_evaluations=evaluations, threads=self.threads)
        return result, time.perf_counter() - started

    def calibrate(self, case: Case) -> None:
        """Fit wall = a + b * evaluations from warm runs at two budgets (medians of 3 seeds)."""
        pop = case.scenario.planner.population
        self._plan(case, 999, 4 * pop)  # compile / warm the caches
        lo_e, hi_e = 10 * pop, 200 * pop
        points = []
        for e in (lo_e, hi_e):
            walls, evals = [], []
            for seed in (991, 992, 993):
                result, wall = self._plan(case, seed, e)
                walls.append(wall)
                evals.append(result.evaluations)
            points.append((median(evals), median(walls)))
        (e0, t0), (e1, t1) = points
        b = max((t1 - t0) / max(e1 - e0, 1.0), 1e-9)
        self.fit[case.name] = (max(t0 - b * e0, 0.0), b)

    def refit(self, case: Case) -> None:
        """Update the fit from the timed runs so far, so that one slow calibration does not skew the budgets.

        The fixed part is the median wall of the runs at the smallest evaluation count, the slope the
        median of (wall - fixed) / evaluations over the runs with at least 20 iterations' worth.
        """
        pop = case.scenario.planner.population
        a, b = self.fit[case.name]
        seen = self.seen.get(case.name, [])
        small = [w for e, w in seen if e <= 4 * pop]
        if small:
            a = median(small)
        large = [(w - a) / e for e, w in seen if e >= 20 * pop]
        if large:
            b = max(median(large), 1e-9)
        self.fit[case.name] = (a, b)

    def evaluations_for(self, case: Case, budget: float) -> int:
        a, b = self.fit[case.name]
        pop = case.scenario.planner.population
        return int(max(2 * pop, (budget - a) / b))

    def run(self, case: Case, budget: float, seed: int) -> Run:
        result, wall = self._plan(case, seed, self.evaluations_for(case, budget))
        self.seen.setdefault(case.name, []).append((result.evaluations, wall))
        gap, ok, length = case.gap(result.path)
        return Run(self.name, case.name, budget, seed, wall, gap, ok,
                   {"evaluations": result.evaluations, "length_m": length})


# -- OMPL -----------------------------------------------------------------------------------------

class KernelChecker:
    """Our feasibility for OMPL: a point or a segment is clean by the cost kernel (as lattice3d's _Checker).

    The segment a->b is measured as the polyline a, a, b, b, so no leg is a take-off or landing
    leg exempt from the ground band; a point is the zero-length segment p->p. Calls and the time
    spent inside are counted, to show how much of OMPL's time our Python-side checks take.
    """

    def __init__(self, problem):
        self.arrays = problem.arrays
        self.lo = np.asarray(problem.world.bounds_lo, float)
        self.hi = np.asarray(problem.world.bounds_hi, float)
        self.buf = np.empty((4, 3))
        self.out = np.empty(N_TERMS)
        self.calls = 0
        self.seconds = 0.0

    def clean(self, ax, ay, az, bx, by, bz) -> bool:
        t = time.perf_counter()
        lo, hi = self.lo, self.hi
        ok = (lo[0] <= ax <= hi[0] and lo[1] <= ay <= hi[1] and lo[2] <= az <= hi[2]
              and lo[0] <= bx <= hi[0] and lo[1] <= by <= hi[1] and lo[2] <= bz <= hi[2])
        if ok:
            buf = self.buf
            buf[0, 0] = buf[1, 0] = ax
            buf[0, 1] = buf[1, 1] = ay
            buf[0, 2] = buf[1, 2] = az
            buf[2, 0] = buf[3, 0] = bx
            buf[2, 1] = buf[3, 1] = by
            buf[2, 2] = buf[3, 2] = bz
            path_terms_into(buf, self.arrays, math.inf, self.out)
            out = self.out
            ok = out[1] == 0.0 and out[2] == 0.0 and out[3] == 0.0
        self.calls += 1
        self.seconds += time.perf_counter() - t
        return bool(ok)  # a NumPy bool does not cross into OMPL (std::bad_cast)


class OmplPeer:
    def __init__(self, planner: str):
        self.planner = planner
        self.name = {"BITstar": "OMPL BIT*", "InformedRRTstar": "OMPL Informed RRT*"}[planner]

    def run(self, case: Case, budget: float, seed: int) -> Run:
        problem = case.problem
        checker = KernelChecker(problem)
        started = time.perf_counter()
        space = ob.RealVectorStateSpace(3)
        bounds = ob.RealVectorBounds(3)
        for k in range(3):
            bounds.setLow(k, float(checker.lo[k]))
            bounds.setHigh(k, float(checker.hi[k]))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        si = ss.getSpaceInformation()
        ss.setStateValidityChecker(lambda s: checker.clean(s[0], s[1], s[2], s[0], s[1], s[2]))

        class Motion(ob.MotionValidator):
            def checkMotion(self, s1, s2):
                return checker.clean(s1[0], s1[1], s1[2], s2[0], s2[1], s2[2])

        motion = Motion(si)
        si.setMotionValidator(motion)
        start, goal = space.allocState(), space.allocState()
        for k in range(3):
            start[k] = float(problem.departure[k])
            goal[k] = float(problem.arrival[k])
        ss.setStartAndGoalStates(start, goal)
        ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
        ss.setPlanner(og.BITstar(si) if self.planner == "BITstar" else og.InformedRRTstar(si))
        ss.setup()
        ss.solve(SOLVE_SHARE * budget)
        path = None
        raw_m = math.inf
        if ss.haveExactSolutionPath():
            ends_m = float(np.linalg.norm(np.diff(problem.head, axis=0), axis=1).sum()
                           + np.linalg.norm(np.diff(problem.tail, axis=0), axis=1).sum())
            raw_m = ss.getSolutionPath().length() + ends_m  # the full path before simplification
            ss.simplifySolution((1.0 - SOLVE_SHARE) * budget)
            states = ss.getSolutionPath().getStates()
            pts = np.array([[s[0], s[1], s[2]] for s in states], dtype=float)
            path = problem.full_path(pts[1:-1])
        wall = time.perf_counter() - started
        gap, ok, length = case.gap(path)
        return Run(self.name, case.name, budget, seed, wall, gap, ok,
                   {"checks": checker.calls, "check_s": checker.seconds, "raw_m": raw_m, "length_m": length})


# -- part A: report ---------------------------------------------------------------------------------

def curve(runs: list[Run], peer: str, scenario: str, budgets) -> list[tuple[float, float, float, int, int]]:
    """Per budget: (budget, median wall, median gap, valid runs, runs)."""
    rows = []
    for b in budgets:
        rs = [r for r in runs if r.peer == peer and r.scenario == scenario and r.budget == b]
        if rs:
            rows.append((b, median(r.wall_s for r in rs), median(r.gap_pct for r in rs),
                         sum(r.valid for r in rs), len(rs)))
    return rows


def time_to_gap(rows, level: float) -> tuple[float | None, float]:
    """(median wall at the first budget whose median gap <= level, median wall one budget earlier or 0)."""
    before = 0.0
    for _, wall, gap, _, _ in rows:
        if gap <= level:
            return wall, before
        before = wall
    return None, before


def part_a_tables(runs, peers, cases, budgets) -> tuple[list[str], dict]:
    lines: list[str] = []
    verdict = {}
    names = [p.name for p in peers]
    for case in cases:
        lines += [f"### {case.name} (reference {case.reference_m:.3f} m)", "",
                  "Median gap over the seeds (valid runs / runs) and median wall time per budget.", "",
                  "| budget | " + " | ".join(names) + " |",
                  "|---:|" + "---:|" * len(names)]
        curves = {n: curve(runs, n, case.name, budgets) for n in names}
        for i, b in enumerate(budgets):
            cells = []
            for n in names:
                row = curves[n][i] if i < len(curves[n]) else None
                cells.append("" if row is None else f"{fmt_gap(row[2])} ({row[3]}/{row[4]}), {fmt_s(row[1])}")
            lines.append(f"| {b:g} s | " + " | ".join(cells) + " |")
        lines.append("")
        ours = [n for n in names if not n.startswith("OMPL")]
        ompl = [n for n in names if n.startswith("OMPL")]
        lines += [("Time to reach a median gap (the wall time one budget earlier in brackets: the true time "
                  "lies between)."), "",
                  "| gap | " + " | ".join(names) + " | ours best | OMPL best | OMPL best / ours best |",
                  "|---:|" + "---:|" * (len(names) + 3)]
        for level in GAP_LEVELS:
            t = {n: time_to_gap(curves[n], level) for n in names}
            cells = [f"{fmt_s(t[n][0])} ({fmt_s(t[n][1])})" if t[n][0] is not None else "not reached"
                     for n in names]
            best_ours = min((t[n] for n in ours if t[n][0] is not None), default=None, key=lambda x: x[0])
            best_ompl = min((t[n] for n in ompl if t[n][0] is not None), default=None, key=lambda x: x[0])
            ratio, text = ratio_of(best_ompl, best_ours, curves, ompl)
            verdict[(case.name, level)] = ratio
            cells += [fmt_s(best_ours[0]) if best_ours else "not reached",
                      fmt_s(best_ompl[0]) if best_ompl else "not reached", text]
            lines.append(f"| {level:g} % | " + " | ".join(cells) + " |")
        lines.append("")
    return lines, verdict


def ratio_of(best_ompl, best_ours, curves, ompl) -> tuple[tuple[float, float, float] | None, str]:
    """(point, low, high) of OMPL-best time / ours-best time, with its bracket; None when ours never got there."""
    if best_ours is None:
        return None, "ours not reached"
    u_hi, u_lo = best_ours
    if best_ompl is None:
        longest = max((r[1] for n in ompl for r in curves[n]), default=math.nan)
        low = longest / u_hi
        return (low, low, math.inf), f"> {low:.1f}× (OMPL not reached)"
    o_hi, o_lo = best_ompl
    point, low = o_hi / u_hi, o_lo / u_hi
    high = o_hi / u_lo if u_lo > 0 else math.inf
    return (point, low, high), f"{point:.1f}× [{low:.1f}, {high:.1f}]"


def ompl_raw(runs, cases, budgets) -> list[str]:
    """Median gap of OMPL's path before simplification, per budget (kernel-clean, not re-validated)."""
    names = [n for n in ("OMPL BIT*", "OMPL Informed RRT*") if any(r.peer == n for r in runs)]
    lines = ["| scenario | budget | " + " | ".join(f"{n} raw" for n in names) + " | "
             + " | ".join(f"{n} simplified" for n in names) + " |", "|---|---:|" + "---:|" * (2 * len(names))]
    for case in cases:
        for b in budgets:
            raw, simp = [], []
            for n in names:
                rs = [r for r in runs if r.peer == n and r.scenario == case.name and r.budget == b]
                raw.append(fmt_gap(median((r.extra["raw_m"] / case.reference_m - 1.0) * 100.0 for r in rs)))
                simp.append(fmt_gap(median(r.gap_pct for r in rs)))
            lines.append(f"| {case.name} | {b:g} s | " + " | ".join(raw + simp) + " |")
    return lines


def ompl_overhead(runs) -> list[str]:
    lines = [("| scenario | planner | median share of wall in our checks | median checks / run | "
             "median µs / check |"), "|---|---|---:|---:|---:|"]
    for sc in SCENARIOS:
        for name in ("OMPL BIT*", "OMPL Informed RRT*"):
            rs = [r for r in runs if r.peer == name and r.scenario == sc and r.budget >= 0.5]
            if rs:
                share = median(r.extra["check_s"] / r.wall_s for r in rs)
                lines.append(f"| {sc} | {name} | {share:.0%} | {median(r.extra['checks'] for r in rs):.0f} | "
                             f"{median(r.extra['check_s'] / max(r.extra['checks'], 1) * 1e6 for r in rs):.1f} |")
    return lines


# -- part B: pyswarms ----------------------------------------------------------------------------------

def pyswarms_run(case: Case, seed: int, init: str) -> dict:
    """GlobalBestPSO on the NumPy twin of our cost, at our PSO's evaluation budget."""
    sys.path.insert(0, str(ROOT / "tests"))
    import reference as twin  # the NumPy twin of the kernels (tests/reference.py)

    problem = case.problem
    cfg = case.scenario.planner
    prm = PsoParams(population=cfg.population, n_points=cfg.max_waypoints)
    enc = Encoding(problem, prm.n_points)
    stats = {"evaluations": 0, "cost_s": 0.0}

    def objective(xs: np.ndarray) -> np.ndarray:
        t = time.perf_counter()
        costs = np.array([twin.path_cost(twin.decode(x, enc.line, enc.half_m, problem.lo, problem.hi,
                                                     problem.head, problem.tail), problem.arrays, problem.params)
                          for x in xs])
        stats["evaluations"] += len(xs)
        stats["cost_s"] += time.perf_counter() - t
        return costs

    np.random.seed(seed)  # pyswarms draws from NumPy's global generator
    started = time.perf_counter()
    init_pos = (enc.initial_population(prm.population, np.random.default_rng(seed), prm.free_share)
                if init == "ours" else None)
    ones = np.ones(enc.n_vars)
    vmax = prm.vmax_frac * 2.0
    opt = pyswarms.single.GlobalBestPSO(
        n_particles=prm.population, dimensions=enc.n_vars,
        options={"w": prm.w_start, "c1": prm.c1, "c2": prm.c2}, bounds=(-ones, ones),
        velocity_clamp=(-vmax, vmax), bh_strategy="nearest", init_pos=init_pos)
    opt.swarm.velocity = np.zeros_like(opt.swarm.position)  # as ours: no initial roaming
    _, best_u = opt.optimize(objective, iters=cfg.iterations + 1, verbose=False)
    wall = time.perf_counter() - started
    path = twin.decode(best_u, enc.line, enc.half_m, problem.lo, problem.hi, problem.head, problem.tail)
    gap, ok, _ = case.gap(path)
    return {"wall_s": wall, "evaluations": stats["evaluations"], "cost_s": stats["cost_s"],
            "cost": problem.evaluate(path).cost,
            "twin_cost": float(twin.path_cost(path, problem.arrays, problem.params)),
            "gap": gap, "valid": ok}


def our_pso_run(case: Case, seed: int, threads: int) -> dict:
    numba.set_num_threads(threads)
    cfg = case.scenario.planner
    started = time.perf_counter()
    result = plan(replace(case.problem), "pso", seed=seed, iterations=cfg.iterations, population=cfg.population,
                  n_points=cfg.max_waypoints, max_leg_m=case.scenario.vehicle.max_leg_m, threads=threads)
    wall = time.perf_counter() - started
    gap, ok, _ = case.gap(result.path)
    return {"wall_s": wall, "evaluations": result.evaluations, "cost": result.breakdown.cost, "gap": gap, "valid": ok}


def part_b(cases, seeds: int, inits: list[str], threads: list[int], log) -> list[str]:
    lines = [("| scenario | planner | evaluations | median µs / evaluation (whole run) | "
             "median µs / evaluation (cost only) | median wall | median cost | median gap | valid |"),
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for case in cases:
        for t in threads:
            our_pso_run(case, 999, t)  # warm
        results: dict[str, list[dict]] = {}
        for seed in range(1, seeds + 1):
            for t in threads:
                results.setdefault(f"our pso, Numba ({t}T)", []).append(our_pso_run(case, seed, t))
            for init in inits:
                r = pyswarms_run(case, seed, init)
                results.setdefault(f"pyswarms GlobalBestPSO, NumPy twin ({init} init)", []).append(r)
            log(f"B {case.name} seed {seed} done")
        for name, rs in results.items():
            per_eval = median(r["wall_s"] / r["evaluations"] * 1e6 for r in rs)
            cost_only = median(r["cost_s"] / r["evaluations"] * 1e6 for r in rs) if "cost_s" in rs[0] else math.nan
            lines.append(f"| {case.name} | {name} | {median(r['evaluations'] for r in rs):.0f} | {per_eval:.1f} | "
                         f"{'—' if math.isnan(cost_only) else f'{cost_only:.1f}'} | "
                         f"{fmt_s(median(r['wall_s'] for r in rs))} | {median(r['cost'] for r in rs):.3f} | "
                         f"{fmt_gap(median(r['gap'] for r in rs))} | {sum(r['valid'] for r in rs)}/{len(rs)} |")
        twin_dev = max((abs(r["cost"] - r["twin_cost"]) / max(abs(r["cost"]), 1.0)
                        for k, rs in results.items() if k.startswith("pyswarms") for r in rs), default=math.nan)
        lines.append(f"| {case.name} | (largest relative kernel-vs-twin difference on pyswarms' final paths: "
                     f"{twin_dev:.1e}) | | | | | | | |")
    return lines


# -- main -------------------------------------------------------------------------------------------

def dist_size_mb(name: str) -> str:
    try:
        files = md.distribution(name).files or []
        total = sum((f.size or 0) for f in files)
        return f"{md.version(name)} ({total / 2**20:.1f} MiB installed)"
    except md.PackageNotFoundError:
        return "not installed"


def source_state() -> str:
    """The commit the run imported and the files under src/ that differed from it (others edit too)."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "src"], cwd=ROOT, capture_output=True,
                               text=True, check=True).stdout.split("\n")
    except (OSError, subprocess.CalledProcessError):
        return "unknown (no git)"
    changed = [line[3:] for line in dirty if line.strip()]
    return head + (f", with uncommitted changes in {', '.join(changed)}" if changed else ", clean")


def loadavg() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "unknown"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds per budget and peer in part A (default 10)")
    ap.add_argument("--budgets", default="0.002,0.005,0.01,0.02,0.05,0.1,0.2,0.5,1,2,5",
                    help="wall budgets in seconds, comma-separated (part A)")
    ap.add_argument("--threads", default="1,2", help="Numba thread counts for our planners, comma-separated")
    ap.add_argument("--pso-seeds", type=int, default=10, help="seeds in part B (default 10)")
    ap.add_argument("--pyswarms-init", default="ours,uniform", help="pyswarms initial swarms: ours, uniform")
    ap.add_argument("--skip-ompl", action="store_true", help="skip part A's OMPL peers")
    ap.add_argument("--skip-pyswarms", action="store_true", help="skip part B")
    ap.add_argument("--skip-a", action="store_true", help="skip part A entirely")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "peers.md")
    args = ap.parse_args()
    budgets = sorted(float(b) for b in args.budgets.split(","))
    threads = [int(t) for t in args.threads.split(",")]
    inits = [s.strip() for s in args.pyswarms_init.split(",") if s.strip()]
    command = "python benchmarks/peers.py " + " ".join(sys.argv[1:])
    began = time.perf_counter()
    load_before = loadavg()

    samples: list[float] = []  # 1-minute load average, sampled at every progress line

    def log(msg: str) -> None:
        load = loadavg()
        if load[:1].isdigit():
            samples.append(float(load.split()[0]))
        print(f"[{time.perf_counter() - began:7.1f} s] load {load}: {msg}", file=sys.stderr, flush=True)

    notes = []
    if OMPL_MISSING and not args.skip_ompl:
        log(OMPL_MISSING)
        notes.append(f"- skipped: {OMPL_MISSING}")
    if PYSWARMS_MISSING and not args.skip_pyswarms:
        log(PYSWARMS_MISSING)
        notes.append(f"- skipped: {PYSWARMS_MISSING}")
    use_ompl = not (args.skip_ompl or OMPL_MISSING or args.skip_a)
    use_pyswarms = not (args.skip_pyswarms or PYSWARMS_MISSING)

    cases = [Case.load(n) for n in SCENARIOS]
    log("references computed")
    lines = ["# Peers: OMPL and pyswarms against our planners (issue 7, item 4)", "",
             f"- command: `{command}`",
             f"- date: {dt.datetime.now().astimezone().isoformat(timespec='seconds')}",
             (f"- machine: {platform.machine()}, {os.cpu_count()} cores ({len(os.sched_getaffinity(0))} usable), "
             f"Python {platform.python_version()}, {platform.system()} {platform.release()}"),
             (f"- packages: numpy {md.version('numpy')}, numba {md.version('numba')}, "
             f"ompl {dist_size_mb('ompl')}, pyswarms {dist_size_mb('pyswarms')}, scipy {dist_size_mb('scipy')} "
             "(pulled in by pyswarms)"),
             f"- source: {source_state()}",
             (f"- load average (1, 5, 15 min) at the start: {load_before}; at the end: LOAD_END; "
             "1-min load sampled during the run: LOAD_SAMPLES"),
             "- total time: TOTAL_TIME", *notes, ""]

    goal_lines: list[str] = []
    if not args.skip_a:
        if ou is not None:
            ou.setLogLevel(ou.LogLevel.LOG_ERROR)
            ou.RNG.setSeed(1)  # once per process: OMPL's runs then differ by their place in the sequence
        peers = [OurPeer(a, t) for t in threads for a in OURS]
        if use_ompl:
            peers += [OmplPeer(p) for p in OMPL_PLANNERS]
        for case in cases:
            for p in peers:
                if isinstance(p, OurPeer):
                    p.calibrate(case)
                else:
                    p.run(case, 0.05, 0)  # warm
            log(f"calibrated on {case.name}: " + ", ".join(
                f"{p.name} {p.fit[case.name][0] * 1e3:.1f} ms + {p.fit[case.name][1] * 1e6:.2f} µs/eval"
                for p in peers if isinstance(p, OurPeer)))
        runs: list[Run] = []
        for case in cases:
            for seed in range(1, args.seeds + 1):
                for b in budgets:
                    for p in peers:  # interleaved: a change of load hits every peer alike
                        runs.append(p.run(case, b, seed))
                for p in peers:
                    if isinstance(p, OurPeer):
                        p.refit(case)
                log(f"A {case.name} seed {seed} done")
        table, verdict = part_a_tables(runs, peers, cases, budgets)
        lines += ["## A. Time to gap on the shipped 3-D scenarios", "",
                  (f"{args.seeds} seeds per budget and peer. `boa (1T)` is our BOA with Numba on 1 thread, `(2T)` on "
                  "2 (our batch cost runs one path per thread); OMPL runs single-threaded. OMPL gets "
                  f"`solve({SOLVE_SHARE:g} B)` then `simplifySolution({1 - SOLVE_SHARE:g} B)`; ours an evaluation "
                  "budget from the fit below. Wall times are measured (setup included, validation excluded)."), "",
                  ("Our planners' timing fits (wall = fixed + per evaluation x evaluations), as refitted from the "
                   "timed runs after each seed; these are the final ones:"), ""]
        for case in cases:
            lines.append(f"- {case.name}: " + ", ".join(
                f"{p.name} {p.fit[case.name][0] * 1e3:.1f} ms + {p.fit[case.name][1] * 1e6:.2f} µs/eval"
                for p in peers if isinstance(p, OurPeer)))
        lines += [""] + table
        if use_ompl:
            lines += ["OMPL's time in our Python-side collision callbacks (budgets >= 0.5 s):", ""]
            lines += ompl_overhead(runs) + [""]
            lines += [("What OMPL's path simplification contributes: median gap of the planner's own path "
                      "(before `simplifySolution`) and after it."), ""]
            lines += ompl_raw(runs, cases, budgets) + [""]
            goal_lines = goal_text(verdict, cases)
        else:
            goal_lines = ["Goal not assessed: OMPL was skipped."]
    if use_pyswarms:
        log("part B")
        lines += ["## B. pyswarms against our PSO at equal evaluations", "",
                  (f"{args.pso_seeds} seeds; each scenario's population and iterations; our PSO's constants "
                  "for pyswarms (see the docstring). µs / evaluation (whole run) is the run's wall time divided "
                  "by its evaluations; (cost only) is the time inside pyswarms' objective (NumPy twin). "
                  "Costs are re-evaluated by our kernel; gaps are of validated lengths."), ""]
        lines += part_b(cases, args.pso_seeds, inits, threads, log) + [""]
    if goal_lines:
        lines += ["## Goal", ""] + goal_lines + [""]
    lines += ["## How feasibility was matched", "",
              ("- OMPL's state validity checker and motion validator call our cost kernel "
              "(`core.cost.path_terms_into`) on the point or segment, as the 3-D reference's checker does: valid "
              "means no grown solid entered (exact segment-solid intervals) and the kernel's ground band kept "
              "(solids grown by the safety margin, the band `[max(margin, min AGL) + pad, max AGL - pad]` with the "
              "kernel's 0.1 m pad, sampled with a slope-bounded step), plus inside the bounds. That is the feasibility "
              "our planners' cost is zero-penalty on, so OMPL and ours search the same free space."),
              ("- OMPL plans from the departure (the top of the vertical take-off climb) to the goal; the take-off leg "
              "is added as for our planners (`PlanningProblem.full_path`), so both are measured on the same "
              "full path."),
              ("- Every final path, OMPL's and ours, is re-checked by the independent validator "
              "(`safety.validator.validate_path`); only validated paths get a finite gap."),
              ("- Our reference in 3-D is an upper bound (lattice + tightening, kernel-checked), so gaps can go "
              "below 0; OMPL's paths have free vertices and can undercut it, ours have the scenario's K "
              "waypoints."), ""]
    lines += CAVEATS
    total = time.perf_counter() - began
    text = "\n".join(lines).replace("LOAD_END", loadavg()).replace("TOTAL_TIME", f"{total:.0f} s")
    sampled = (f"min {min(samples):.2f}, median {median(samples):.2f}, max {max(samples):.2f} ({len(samples)} samples)"
               if samples else "none")
    text = text.replace("LOAD_SAMPLES", sampled)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    log(f"wrote {args.out}")
    if ob is not None:
        # OMPL 2.0.1's nanobind module reports its own leaked references at interpreter exit; the
        # report is written, so leave without that noise.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)


CAVEATS = [
    "## Caveats", "",
    ("- OMPL calls our collision check through Python callbacks (the µs / check above: the kernel call "
     "plus the binding's overhead); Informed RRT* spends a large share of its time there. A C++ checker "
     "would make OMPL faster still, so this set-up favours our planners, not OMPL."),
    ("- OMPL runs on one thread; ours are shown at 1 and 2 Numba threads. Our batch cost spreads one "
     "population (50 paths) over the threads; on this shared 2-core machine that seldom pays for the "
     "parallel launch, so the 2-thread rows are not faster."),
    ("- Our planners pay a fixed cost per call before their first iteration (the fit's fixed part: the "
     "initial population, its seeding through the free-space decomposition, built anew in every run here, "
     "and the final evaluation). It is the floor of our times at the smallest budgets."),
    ("- Much of OMPL's speed is its path simplifier (shortcutting, vertex reduction, B-spline smoothing, "
     "each move checked by our kernel): compare its raw and simplified gaps above."),
    ("- OMPL's generator is seeded once per process (`RNG.setSeed(1)`) and its runs are time-bounded, so "
     "for OMPL a seed is only a repetition index; ours are reproducible per seed and evaluation budget."),
    ("- A time to gap is only as fine as the budget grid (the bracket gives the previous budget's time); "
     "our planners' walls come out near their budgets from the timing fit, not exactly on them."),
    "",
]


def goal_text(verdict, cases) -> list[str]:
    out = [(f'"Our planners reach a given gap to the reference at least {GOAL_RATIO:g}x sooner than OMPL\'s best '
           'planner on the shipped 3-D scenarios": OMPL-best time / ours-best time, point estimate [bracket].'), ""]
    met_all = True
    for case in cases:
        for level in GOAL_LEVELS:
            r = verdict.get((case.name, level))
            if r is None:
                out.append(f"- {case.name}, {level:g} % gap: ours never reached it -> not met")
                met_all = False
                continue
            point, low, high = r
            ok = low >= GOAL_RATIO
            met_all &= ok
            state = ("met" if ok else
                     "not met" if high < GOAL_RATIO else "not shown (the bracket straddles 10x)")
            out.append(f"- {case.name}, {level:g} % gap: {point:.1f}x [{low:.1f}, {high:.1f}] -> {state}")
    out += ["", (f"**Goal {'met' if met_all else 'not met'}** on the measured budgets "
            "(met only when even the bracket's low end is >= 10x at both gaps on both scenarios).")]
    return out


if __name__ == "__main__":
    main()
