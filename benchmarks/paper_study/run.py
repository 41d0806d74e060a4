"""Reproduce the seed paper's comparison of BOA, PSO and ACO with "random" and "tuned" parameters.

    python benchmarks/paper_study/run.py [--seeds 20] [--out benchmarks/paper_study/RESULTS.md]

* "random" parameters are the scenario's own ``[planner]`` values (population, iterations,
  intermediate points), as the paper's first runs use whatever the defaults were;
* "tuned" parameters come from the greedy search of ``uavpath-mission tune``
  (``uavpath_mission.cli.tuning.tune``, imported, not copied), run per scenario and planner on
  seeds 1..``--tune-seeds``;
* both are then run on seeds 1..``--seeds`` and summarised per planner by medians: the cost
  after the first iteration (``history[0]``), the final cost, the drop, the iterations until
  the best cost came within 0.1 % of its final value, the gap of the final cost to the
  reference optimum, the validator-clean rate and the evaluations spent;
* an ablation runs BOA with and without its intelligent throwing agent (``BoaParams(agent=False)``)
  on fig08, fig10 and fig11 over the same seeds.

Work is spread over ``--jobs`` processes (default: every CPU); every run is seeded, so the
numbers do not depend on the number of processes.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uavpath_mission.cli.compare_cmd import CONVERGED_WITHIN
from uavpath_mission.cli.tuning import DEFAULT_GRID, DEFAULT_SEEDS, Candidate, RunRecord, Study, run_once, tune
from uavpath_mission.planning.boa import BoaParams, BoaPlanner
from uavpath_mission.planning.problem import Termination
from uavpath_mission.planning.run import split_long_legs
from uavpath_mission.safety.validator import validate_path
from uavpath_mission.scenario.load import load_scenario

ROOT = Path(__file__).resolve().parents[2]
MISSIONS = ROOT / "missions"
STUDY_SCENARIOS = ("fig08_circles_2d", "fig12_terrain_3d")
ABLATION_SCENARIOS = ("fig08_circles_2d", "fig10_apf_trap_2d", "fig11_spheres_3d")
ALGORITHMS = ("boa", "pso", "aco")
TUNE_SEEDS = 3  # fewer than the command's 5, to keep the whole study under ~10 minutes on 2 CPUs

# The paper's "random parameters" results (Fig. 19 and the text around Fig. 17):
# initial cost -> final cost, iterations until it stopped changing. No numbers are printed for
# the tuned runs, only that "choosing optimal parameters ... reduces the path costs in all three".
PAPER = {
    ("fig08_circles_2d", "boa"): (314, 295, 15),
    ("fig08_circles_2d", "pso"): (314, 297, 40),
    ("fig08_circles_2d", "aco"): (314, 304, 10),
    ("fig12_terrain_3d", "boa"): (265, 246, 32),
    ("fig12_terrain_3d", "pso"): (254, 251, 10),
    ("fig12_terrain_3d", "aco"): (257, 254, 30),
}

_STUDIES: dict[str, Study] = {}  # per process: the reference optimum of fig12 takes seconds


def study(name: str) -> Study:
    if name not in _STUDIES:
        _STUDIES[name] = Study.of(load_scenario(MISSIONS / f"{name}.toml"))
    return _STUDIES[name]


# ---------------------------------------------------------------------------------------------
# Jobs (run in worker processes; everything they return pickles)
# ---------------------------------------------------------------------------------------------


def job_tune(name: str, algorithm: str, tune_seeds: int) -> dict[str, Any]:
    s = study(name)
    started = time.perf_counter()
    t = tune(s, algorithm, Candidate.of(s.scenario.planner), range(1, tune_seeds + 1))
    return {"start": t.start.candidate, "chosen": t.chosen.candidate, "start_median": t.start.median,
            "chosen_median": t.chosen.median, "steps": [(st.parameter, st.old, st.new, st.gain) for st in t.steps
                                                        if st.old != st.new],
            "rounds": t.rounds, "runs": t.runs, "seconds": time.perf_counter() - started}


def job_runs(name: str, algorithm: str, cand: Candidate, seeds: int) -> list[RunRecord]:
    s = study(name)
    return [run_once(s, algorithm, cand, seed) for seed in range(1, seeds + 1)]


def job_ablation(name: str, agent: bool, seeds: int) -> list[RunRecord]:
    """BOA with or without the throwing agent: ``planning.run.plan`` with other BoaParams."""
    s = study(name)
    cfg, sc = s.scenario.planner, s.scenario
    planner = BoaPlanner(BoaParams(population=cfg.population, n_points=cfg.max_waypoints, agent=agent))
    out = []
    for seed in range(1, seeds + 1):
        started = time.perf_counter()
        result = planner.solve(s.problem, Termination(cfg.iterations), np.random.default_rng(seed))
        path = result.path if sc.vehicle.max_leg_m is None else split_long_legs(result.path, sc.vehicle.max_leg_m)
        report = validate_path(path, sc.world, s.limits, sc.start, sc.goal)
        out.append(RunRecord(seed, bool(report.ok), float(result.breakdown.cost), float(report.length_m),
                             float(result.history[0]), np.asarray(result.history), int(result.iterations),
                             int(result.evaluations), time.perf_counter() - started))
    return out


def job_reference(name: str) -> tuple[float, str, bool]:
    r = study(name).reference
    return r.length_m, r.method, r.exact


# ---------------------------------------------------------------------------------------------
# Summaries
# ---------------------------------------------------------------------------------------------


def iterations_to_converge(history: np.ndarray) -> int:
    final = history[-1]
    return int(np.flatnonzero(history <= final + abs(final) * CONVERGED_WITHIN)[0] + 1)


@dataclass(frozen=True)
class Row:
    initial: float
    final: float
    drop: float
    converge: float
    gap_pct: float
    length_m: float
    length_gap_pct: float
    valid: float
    evaluations: float


def summarise(runs: list[RunRecord], reference_m: float) -> Row:
    initial = np.array([r.initial_cost for r in runs])
    final = np.array([r.cost for r in runs])
    length = np.array([r.length_m for r in runs])
    return Row(initial=float(np.median(initial)), final=float(np.median(final)),
               drop=float(np.median(initial - final)),
               converge=float(np.median([iterations_to_converge(r.history) for r in runs])),
               gap_pct=(float(np.median(final)) / reference_m - 1) * 100,
               length_m=float(np.median(length)), length_gap_pct=(float(np.median(length)) / reference_m - 1) * 100,
               valid=float(np.mean([r.valid for r in runs])),
               evaluations=float(np.median([r.evaluations for r in runs])))


def params(c: Candidate) -> str:
    return f"{c.population} / {c.iterations} / {c.max_waypoints}"


def report(args, refs, tunings, runs, ablation, seconds: float) -> str:
    n = args.seeds
    out = [
        "# Paper study: BOA, PSO and ACO with the scenario's and with tuned parameters",
        "",
        f"Produced by `python benchmarks/paper_study/run.py --seeds {n} --tune-seeds {args.tune_seeds}` "
        f"in {seconds / 60:.1f} min on {os.cpu_count()} CPUs ({platform.python_implementation()} "
        f"{platform.python_version()}). Seeds 1..{n}; every number is a median over them unless it "
        "is a rate. Runs are seeded, so a rerun gives the same numbers.",
        "",
        "## How our cost is defined, and why the paper's numbers are not comparable",
        "",
        "Our cost is the paper's Eq. 21 as we read it (`docs/cost-and-validation.md`): "
        "`F = L + w1 * (C_len + C_n + T_len) + w2 * E`, in metres, where `L` is the path length, "
        "`C_len` the length of the path inside obstacles grown by the safety margin (exact chords), "
        "`C_n` the number of (leg, obstacle) collisions, `T_len` the length flown outside the "
        "allowed height band above the terrain, and `E` the excess of the length over the "
        "operational range OP; `w1 = 3`, `w2 = 2` (Table 1). A collision-free path within OP "
        "therefore costs exactly its length, and the gap to the reference optimum (the exact "
        "tangent-graph shortest path in 2-D, a refined lattice upper bound in 3-D, "
        "`docs/reference-optimum.md`) is a gap in length. \"Valid\" is the independent validator's "
        "verdict (solids exactly, ground to 1 cm, bounds, altitude band, range).",
        "",
        "The paper's raw costs (314 -> 295 and so on) cannot be compared with ours: it prints "
        "neither the unit of its cost nor the coordinates of its obstacles, peaks and bounds "
        "(our `missions/*.toml` are reconstructions that keep only Table 1's end points and "
        "weights), and its 3-D costs (about 250) are four times the 64 m straight line between "
        "Table 1's end points, so they carry terms or scales that cannot be recovered. What can be compared "
        "is the shape: the relative drop from the first iteration to the end, how fast it "
        "happens, and the ranking of the planners.",
        "",
        "## Random (scenario) and tuned parameters",
        "",
        "`params` is population / iterations / intermediate points (K). \"initial\" is `history[0]`, "
        "the best cost after the first iteration (the planners record no cost for the initial "
        "population itself; it is at least this). \"drop\" is the median of the per-seed drops. "
        "\"conv. it\" is the iterations until the best cost came within 0.1 % of its final value. "
        "\"gap\" is the gap of the median final cost to the reference. The paper's column gives "
        "its initial -> final cost (drop) and iterations for the random-parameter runs (Figs 17, "
        "19 and the text); it gives no numbers for the tuned runs.",
        "",
    ]
    for name in STUDY_SCENARIOS:
        ref_m, method, exact = refs[name]
        out += [f"### {name} (reference {ref_m:.3f} m, {'exact' if exact else 'upper bound'})", "",
                "| planner | parameters | params | initial | final | drop | conv. it | gap | valid | evaluations "
                "| paper (random) |",
                "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---|"]
        for algorithm in ALGORITHMS:
            for setting in ("random", "tuned"):
                cand = tunings[name, algorithm]["start" if setting == "random" else "chosen"]
                r = summarise(runs[name, algorithm, setting], ref_m)
                p0, p1, pit = PAPER[name, algorithm]
                paper = f"{p0} -> {p1} ({p0 - p1}, {pit} it)" if setting == "random" else "lower (no numbers)"
                out.append(f"| {algorithm} | {setting} | {params(cand)} | {r.initial:.3f} | {r.final:.3f} | "
                           f"{r.drop:.3f} | {r.converge:.0f} | {r.gap_pct:.2f} % | {r.valid:.0%} | "
                           f"{r.evaluations:.0f} | {paper} |")
        out.append("")
    out += ["### The greedy search", "",
            f"`tune(...)` from `uavpath_mission.cli.tune_cmd`, on seeds 1..{args.tune_seeds} (which overlap "
            "the evaluation seeds), the default grids "
            + ", ".join(f"{p} {{{','.join(map(str, v))}}}" for p, v in DEFAULT_GRID.items())
            + ", a 0.1 % tolerance, at most 3 rounds, no equal-budget constraint (so it may buy "
            "quality with evaluations: compare the evaluations column).", "",
            "| scenario | planner | start | chosen | median cost (tuning seeds) | changes | rounds | runs | time |",
            "|---|---|---|---|---|---|---:|---:|---:|"]
    for name in STUDY_SCENARIOS:
        for algorithm in ALGORITHMS:
            t = tunings[name, algorithm]
            changes = "; ".join(f"{p} {a} -> {b} (-{g:.3f})" for p, a, b, g in t["steps"]) or "none"
            out.append(f"| {name} | {algorithm} | {params(t['start'])} | {params(t['chosen'])} | "
                       f"{t['start_median']:.3f} -> {t['chosen_median']:.3f} | {changes} | {t['rounds']} | "
                       f"{t['runs']} | {t['seconds']:.0f} s |")
    out += ["", "## Ablation: BOA with and without the intelligent throwing agent", "",
            "Scenario parameters, seeds 1..%d. \"length\" is the median validated length and \"gap\" its "
            "gap to the reference; \"final\" is the median cost." % n, "",
            "| scenario | reference | agent | length | gap | final | valid | evaluations | conv. it |",
            "|---|---:|---|---:|---:|---:|---:|---:|---:|"]
    for name in ABLATION_SCENARIOS:
        ref_m = refs[name][0]
        for agent in (True, False):
            r = summarise(ablation[name, agent], ref_m)
            out.append(f"| {name} | {ref_m:.3f} | {'on' if agent else 'off'} | {r.length_m:.3f} | "
                       f"{r.length_gap_pct:.2f} % | {r.final:.3f} | {r.valid:.0%} | {r.evaluations:.0f} | "
                       f"{r.converge:.0f} |")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="evaluation seeds 1..N (default 20)")
    ap.add_argument("--tune-seeds", type=int, default=TUNE_SEEDS,
                    help=f"seeds 1..N of the greedy search (default {TUNE_SEEDS}; the command's is {DEFAULT_SEEDS})")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("RESULTS.md"))
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args(argv)
    if args.seeds < 1 or args.tune_seeds < 1 or args.jobs < 1:
        ap.error("--seeds, --tune-seeds and --jobs must be >= 1")

    started = time.perf_counter()
    refs: dict[str, tuple[float, str, bool]] = {}
    tunings: dict[tuple[str, str], dict[str, Any]] = {}
    runs: dict[tuple[str, str, str], list[RunRecord]] = {}
    ablation: dict[tuple[str, bool], list[RunRecord]] = {}
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        pending: dict[Any, tuple] = {}
        # Longest first: the searches, then the fixed runs.
        for name in STUDY_SCENARIOS[::-1]:
            for algorithm in ALGORITHMS:
                pending[pool.submit(job_tune, name, algorithm, args.tune_seeds)] = ("tune", name, algorithm)
        for name in STUDY_SCENARIOS:
            for algorithm in ALGORITHMS:
                cand = Candidate.of(load_scenario(MISSIONS / f"{name}.toml").planner)
                pending[pool.submit(job_runs, name, algorithm, cand, args.seeds)] = ("runs", name, algorithm, "random")
        for name in ABLATION_SCENARIOS:
            for agent in (True, False):
                pending[pool.submit(job_ablation, name, agent, args.seeds)] = ("ablation", name, agent)
            pending[pool.submit(job_reference, name)] = ("ref", name)
        pending[pool.submit(job_reference, "fig12_terrain_3d")] = ("ref", "fig12_terrain_3d")
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                key = pending.pop(fut)
                value = fut.result()
                kind = key[0]
                if kind == "tune":
                    tunings[key[1:]] = value
                    pending[pool.submit(job_runs, key[1], key[2], value["chosen"], args.seeds)] = (
                        "runs", key[1], key[2], "tuned")
                    print(f"tuned {key[1]} {key[2]}: {params(value['start'])} -> {params(value['chosen'])} "
                          f"({value['seconds']:.0f} s)", file=sys.stderr)
                elif kind == "runs":
                    runs[key[1:]] = value
                elif kind == "ablation":
                    ablation[key[1:]] = value
                else:
                    refs[key[1]] = value
    seconds = time.perf_counter() - started
    text = report(args, refs, tunings, runs, ablation, seconds)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text, encoding="utf-8")
    print(f"wrote {args.out} in {seconds / 60:.1f} min", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
