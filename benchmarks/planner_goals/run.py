"""Issue 3's planner goals, measured: writes ``benchmarks/planner_goals/RESULTS.md``.

    python benchmarks/planner_goals/run.py [--seeds 20]

For every shipped scenario, through the real CLI (``uavpath-mission compare --json``):

1. every planner at the scenario's own settings (BOA's default run): validator-clean rate and
   median gap of the path length to the reference optimum;
2. BOA, PSO and ACO at one evaluation budget, ``population x (iterations + 1)`` (what PSO and
   ACO spend at the scenario's settings): median cost, so the ranking is at equal work;
3. the same budget with the final refinement swapped: BOA without it, PSO and ACO with BOA's
   (``polish_share`` 0.15), so it shows what BOA's lead owes to the refinement;
4. the default BOA run (50 x 100 on fig11, once compiled): median wall time of 20 plans.
"""

from __future__ import annotations

import argparse
import io
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from uavpath_mission.cli.main import main as cli_main
from uavpath_mission.cli.study import problem_of
from uavpath_mission.planning.run import plan
from uavpath_mission.scenario.load import load_scenario

ROOT = Path(__file__).resolve().parents[2]
MISSIONS = sorted((ROOT / "missions").glob("*.toml"))
PLANNERS = ("boa", "pso", "aco")


def compare(path: Path, seeds: int, *extra: str) -> dict:
    out, err = io.StringIO(), io.StringIO()
    code = cli_main(["compare", str(path), "--seeds", str(seeds), "--algorithms", ",".join(PLANNERS),
                     "--json", *extra], stdout=out, stderr=err)
    if code != 0:
        raise SystemExit(f"compare {path.name} failed: {err.getvalue().strip()}")
    return json.loads(out.getvalue())


def pct(v) -> str:
    return "-" if v is None else f"{v:.2f} %"


def default_boa_ms(repeats: int = 20) -> float:
    sc = load_scenario(ROOT / "missions" / "fig11_spheres_3d.toml")
    problem = problem_of(sc, sc.planner)
    plan(problem, "boa", seed=1, iterations=100, population=50, n_points=sc.planner.max_waypoints)
    times = []
    for seed in range(1, repeats + 1):
        t = time.perf_counter()
        plan(problem, "boa", seed=seed, iterations=100, population=50, n_points=sc.planner.max_waypoints)
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e3


def swapped(sc, seeds: int, budget: int) -> dict[str, tuple[float, float, float]]:
    """Per variant: (median cost, median gap %, kernel-clean rate) at ``budget`` evaluations."""
    from uavpath_mission.cli.study import reference_of
    from uavpath_mission.planning.aco import AcoParams, AcoPlanner
    from uavpath_mission.planning.boa import BoaParams, BoaPlanner
    from uavpath_mission.planning.problem import Termination
    from uavpath_mission.planning.pso import PsoParams, PsoPlanner

    cfg = sc.planner
    size = {"population": cfg.population, "n_points": cfg.max_waypoints}
    variants = {
        "boa, no refinement": BoaPlanner(BoaParams(**size, polish_share=0.0)),
        "pso + refinement": PsoPlanner(PsoParams(**size, polish_share=0.15)),
        "aco + refinement": AcoPlanner(AcoParams(**size, polish_share=0.15)),
    }
    problem = problem_of(sc, cfg)
    ref = reference_of(sc)
    out = {}
    for name, planner in variants.items():
        runs = [planner.solve(problem, Termination(max_iters=100_000, max_evaluations=budget),
                              np.random.default_rng(seed)) for seed in range(1, seeds + 1)]
        out[name] = (statistics.median(r.breakdown.cost for r in runs),
                     100 * ref.gap(statistics.median(r.breakdown.length_m for r in runs)),
                     sum(r.breakdown.feasible for r in runs) / len(runs))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    started = time.perf_counter()
    lines = ["# Planner goals (issue 3), measured", "",
             f"`python benchmarks/planner_goals/run.py --seeds {args.seeds}`; seeds 1..{args.seeds}; "
             f"{platform.processor() or platform.machine()}, {len(__import__('os').sched_getaffinity(0))} CPUs, "
             f"Python {platform.python_version()}. Gaps are of the validated path length to the reference "
             "(exact in 2-D, an upper bound in 3-D, so a 3-D gap can be negative).", "",
             "## At each scenario's settings", "",
             "| scenario | K | planner | valid | median gap | best | worst | median evaluations |",
             "|---|---|---|---:|---:|---:|---:|---:|"]
    budget_rows = []
    swap_rows = []
    for path in MISSIONS:
        sc = load_scenario(path)
        d = compare(path, args.seeds)
        for name, a in d["algorithms"].items():
            g = a["gap_pct"]
            lines.append(f"| {sc.name} | {sc.planner.max_waypoints} | {name} | {a['collision_free_rate']:.0%} | "
                         f"{pct(g['median'])} | {pct(g['best'])} | {pct(g['worst'])} | "
                         f"{a['evaluations']['median']:.0f} |")
        budget = sc.planner.population * (sc.planner.iterations + 1)
        e = compare(path, args.seeds, "--evaluations", str(budget))
        costs = {n: a["cost"]["median"] for n, a in e["algorithms"].items()}
        gaps = {n: a["gap_pct"]["median"] for n, a in e["algorithms"].items()}
        best = min(costs, key=costs.get)
        budget_rows.append(f"| {sc.name} | {budget} | " + " | ".join(
            f"{costs[n]:.3f} ({pct(gaps[n])})" for n in PLANNERS) + f" | {best} |")
        alt = swapped(sc, args.seeds, budget)
        swap_rows.append(f"| {sc.name} | {costs['boa']:.3f} ({pct(gaps['boa'])}) | " + " | ".join(
            f"{c:.3f} ({pct(g)}){'' if ok == 1 else f', {ok:.0%} clean'}" for c, g, ok in alt.values()) + " |")
    lines += ["", "## At one evaluation budget", "",
              "Median cost (median gap) over the seeds; budget = population x (iterations + 1).", "",
              "| scenario | budget | boa | pso | aco | lowest |", "|---|---:|---:|---:|---:|---|", *budget_rows]
    lines += ["", "## The same budget with the final refinement swapped", "",
              "Median cost (median gap of the median length) over the same seeds: BOA as shipped (from the "
              "table above), BOA without its refinement, PSO and ACO given BOA's (15 % of the budget). "
              "Not a goal; it shows what BOA's lead owes to the refinement.", "",
              "| scenario | boa | boa, no refinement | pso + refinement | aco + refinement |",
              "|---|---:|---:|---:|---:|", *swap_rows]
    lines += ["", "## Speed", "", f"Default BOA run (50 butterflies x 100 iterations) on fig11_spheres_3d, "
              f"compiled: median {default_boa_ms():.1f} ms over 20 seeds.", "",
              f"Total {time.perf_counter() - started:.0f} s."]
    out = Path(__file__).with_name("RESULTS.md")
    tmp = out.with_suffix(".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(out)
    print("\n".join(lines))


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
