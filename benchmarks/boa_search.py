"""Random search over BOA's settings at equal evaluation budgets (how the defaults were chosen).

    python benchmarks/boa_search.py [--trials 40] [--seeds 8] [--held-out 11-20] [--rng 1]

Each trial draws p, c0, a, stall_iters, throw0, s0, free_share and ratio_max from wide ranges
and scores it on every shipped scenario: the median gap of the validated length to the reference
over seeds 1..N, at the budget population x (iterations + 1) (what PSO and ACO spend at the
scenario's settings). The score is the sum over scenarios of (gap - the better of PSO's and
ACO's gap at the same budget), each term capped at +3 points. Prints one line per trial, then
the three best re-scored on the held-out seeds.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from uavpath_mission.cli.study import problem_of, reference_of
from uavpath_mission.planning.boa import BoaParams, BoaPlanner
from uavpath_mission.planning.problem import Termination
from uavpath_mission.planning.registry import make_planner
from uavpath_mission.scenario.load import load_scenario

MISSIONS = sorted((Path(__file__).resolve().parents[1] / "missions").glob("*.toml"))


def setups():
    out = []
    for path in MISSIONS:
        sc = load_scenario(path)
        out.append((sc, problem_of(sc, sc.planner), reference_of(sc).length_m))
    return out


def median_gap(sc, problem, ref_m, seeds, planner_of) -> float:
    budget = sc.planner.population * (sc.planner.iterations + 1)
    gaps = []
    for seed in seeds:
        r = planner_of(sc).solve(problem, Termination(10**6, None, budget), np.random.default_rng(seed))
        gaps.append((r.breakdown.length_m / ref_m - 1) * 100 if r.breakdown.feasible else 50.0)
    return float(np.median(gaps))


def boa(prm):
    return lambda sc: BoaPlanner(replace(prm, n_points=sc.planner.max_waypoints, population=sc.planner.population))


def peer(name):
    return lambda sc: make_planner(name, population=sc.planner.population, n_points=sc.planner.max_waypoints)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--held-out", default="11-20")
    ap.add_argument("--rng", type=int, default=1)
    args = ap.parse_args()
    seeds = range(1, args.seeds + 1)
    a, b = (int(v) for v in args.held_out.split("-"))
    held = range(a, b + 1)
    worlds = setups()
    target = [min(median_gap(sc, pr, ref, seeds, peer("pso")), median_gap(sc, pr, ref, seeds, peer("aco")))
              for sc, pr, ref in worlds]
    rng = np.random.default_rng(args.rng)
    scored = []
    for trial in range(args.trials):
        prm = replace(BoaParams(), p=float(rng.uniform(0.5, 0.95)), c0=float(10 ** rng.uniform(-2, -0.3)),
                      a=float(rng.uniform(0.05, 0.5)), stall_iters=int(rng.integers(2, 13)),
                      throw0=float(rng.uniform(0.1, 1.0)), s0=float(rng.uniform(0.1, 1.0)),
                      free_share=float(rng.uniform(0.1, 0.5)), ratio_max=float(rng.uniform(1.1, 1.6)))
        gaps = [median_gap(sc, pr, ref, seeds, boa(prm)) for sc, pr, ref in worlds]
        score = sum(min(g - t, 3.0) for g, t in zip(gaps, target))
        scored.append((score, prm))
        print(f"{trial:3d} score {score:7.3f} gaps " + " ".join(f"{g:6.2f}" for g in gaps) + f"  {asdict(prm)}", flush=True)
    for score, prm in sorted(scored, key=lambda t: t[0])[:3]:
        gaps = [median_gap(sc, pr, ref, held, boa(prm)) for sc, pr, ref in worlds]
        print(f"held-out {args.held_out}: " + " ".join(f"{g:6.2f}" for g in gaps) + f"  {asdict(prm)}")


if __name__ == "__main__":
    main()
