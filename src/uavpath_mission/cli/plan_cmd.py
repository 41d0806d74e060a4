"""``uavpath-mission plan SCENARIO``: plan, validate independently, write only what passed."""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path
from typing import TextIO

from ..errors import InputError, LinkError, PlanningError
from ..files import write_atomic_all
from ..planning.registry import PLANNERS
from ..scenario.load import (
    MAX_ITERATIONS,
    MAX_POPULATION,
    MAX_SEED,
    MAX_WAYPOINTS,
    load_scenario,
)
from .args import check_out_dir, check_plot_target, positive_int
from .exit_codes import ExitCode
from .export import VehicleCheck, add_export_arguments, build_export, export_summary
from .link_cmd import add_link_arguments, upload
from .progress import ProgressBar
from .render import plan_summary, summary_table
from .study import impossible_world, limits_of, problem_of, proven_impossible


def add_parser(sub) -> None:
    p = sub.add_parser("plan", help="plan a path for a scenario file and validate it")
    p.add_argument("scenario", help="scenario file (missions/*.toml)")
    p.add_argument("--algorithm", choices=PLANNERS, help="planner (default: the scenario's)")
    p.add_argument("--seed", type=positive_int(0, MAX_SEED), help="random seed (default: the scenario's)")
    p.add_argument("--iterations", type=positive_int(1, MAX_ITERATIONS), help="iterations")
    p.add_argument("--population", type=positive_int(4, MAX_POPULATION), help="population size")
    p.add_argument("--waypoints", type=positive_int(1, MAX_WAYPOINTS), metavar="K", help="intermediate points")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="write NAME.path.json, NAME.plan, NAME.waypoints and NAME.geojson here (only if valid)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plot", type=Path, metavar="FILE", help="draw the world and the path (PNG, SVG, PDF)")
    p.add_argument("--cells", choices=("square", "hexagon"), help="with --plot: draw the decomposition too")
    p.add_argument("--cells-level", type=positive_int(1), default=2, metavar="L", help="its level, 1-4 (default 2)")
    add_export_arguments(p)
    # The vehicle's flavour comes from its heartbeat; --firmware (the export's) when it says neither.
    add_link_arguments(p, connect_flag="--upload", required=False, firmware_flag=None)
    p.add_argument("--fly", action="store_true",  # --fly: after the verified upload, fly and check the track
                   help="with --upload: then arm, fly the mission and check the flown track (fly command)")
    p.add_argument("--sim-speed", type=_speed, default=1.0, metavar="K",
                   help="with --upload sim: run the mock vehicle's clock K times faster (default 1)")
    p.set_defaults(run=run)


def _speed(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 1.0 <= v <= 100.0:
        raise argparse.ArgumentTypeError(f"must be in [1, 100], got {text}")
    return v


def _fly():
    """The fly command's module, imported only for ``--fly``."""
    from . import fly_cmd

    return fly_cmd


def run(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> ExitCode:
    check_plot_target(args.plot)
    check_out_dir(args.out)
    if args.cells_level > 4:
        raise InputError(f"--cells-level {args.cells_level}: levels are 1 to 4")
    if args.fly and args.connect is None:  # --fly
        raise InputError("--fly needs --upload CONN (the vehicle to fly)")
    # Options that would silently do nothing are refused, as --fly without --upload is.
    if args.cells is not None and args.plot is None:
        raise InputError("--cells draws the decomposition on the figure: it needs --plot FILE")
    if args.sim_speed != 1.0 and (args.connect is None or args.connect.kind != "sim"):
        raise InputError("--sim-speed sets the mock vehicle's clock: it needs --upload sim")
    if args.rtl_alt is not None and args.end != "rtl":
        raise InputError(f"--rtl-alt {args.rtl_alt:g} sets where an RTL ending returns: it needs --end rtl")
    # Imported here, not above, so that ``plan --help`` loads no Numba kernel module.
    from ..planning.run import plan
    from ..safety.validator import validate_path

    scenario = load_scenario(args.scenario)
    cfg = scenario.planner
    overrides = {"algorithm": args.algorithm, "seed": args.seed, "iterations": args.iterations,
                 "population": args.population, "max_waypoints": args.waypoints}
    cfg = replace(cfg, **{k: v for k, v in overrides.items() if v is not None})
    v = scenario.vehicle
    problem = problem_of(scenario, cfg)

    bar = ProgressBar(stderr, f"{cfg.algorithm} {scenario.name}")
    started = time.perf_counter()
    try:
        result = plan(problem, cfg.algorithm, seed=cfg.seed, iterations=cfg.iterations,
                      population=cfg.population, n_points=cfg.max_waypoints, max_leg_m=v.max_leg_m,
                      progress=bar)
    finally:
        bar.close()
    runtime_s = time.perf_counter() - started

    report = validate_path(result.path, scenario.world, limits_of(scenario), scenario.start, scenario.goal)

    files: list[str] = []
    summary = plan_summary(scenario, result, report, runtime_s, files)
    export = None
    export_error = None
    summary["mission"] = None
    if report.ok and result.stuck_at is None:
        # Refuses (exit 1, with the numbers) a mission over the vehicle's range before any file.
        try:
            export = build_export(scenario, result.path, args)
            summary["mission"] = export_summary(export, args)
        except PlanningError as exc:
            export_error = str(exc)
            summary["mission_error"] = export_error
    if args.plot is not None:
        from .plots import plan_figure  # matplotlib only when a plot is asked for

        cells = None
        if args.cells is not None:
            from ..world.decomposition import decompose

            cells = decompose(scenario.world, problem.arrays, shape=args.cells, level=args.cells_level)
        files.append(str(plan_figure(args.plot, scenario, result.path, cells)))
    if export is not None and args.out is not None:
        outputs = [(args.out / f"{scenario.name}{suffix}", text) for suffix, text in export.texts.items()]
        target = args.out / f"{scenario.name}.path.json"
        files.extend(str(path) for path, _ in outputs)
        files.append(str(target))
        # One set: a failure leaves none of the four, not a new .plan beside an old .waypoints.
        write_atomic_all([*outputs, (target, json.dumps(summary, indent=2) + "\n")])

    upload_error = None
    if export is not None and args.connect is not None:
        # Only a validated path that became a checked mission gets here; upload() verifies it, and
        # `check` re-checks an RTL for a vehicle of the other firmware before anything is sent.
        check = VehicleCheck(scenario, result.path, args, args.connect.text)
        # A return altitude not given is the vehicle's firmware default (None), which is the one
        # `check` validated for the firmware the heartbeat names: fly's gap filling follows it.
        given = args.rtl_alt is not None or v.rtl_alt_m is not None
        try:
            if args.fly:  # --fly: upload, verify, then fly on the same link (time limit: 2x the budget + 60 s)
                summary["upload"], summary["fly"] = _fly().upload_and_fly(
                    export.plan, scenario, args, stderr, 2.0 * export.budget.flight_time_s + 60.0,
                    rtl_alt_m=export.rtl_alt_m if given else None, check=check)
            else:
                summary["upload"] = upload(export.plan, args, stderr, check)
        except LinkError as exc:
            upload_error = str(exc)
            summary["upload_error"] = upload_error
        if check.summary() and "upload" in summary:  # the return as this vehicle flies it, checked
            summary["upload"]["rechecked"] = check.summary()
    if args.json:
        stdout.write(json.dumps(summary) + "\n")
    else:
        stdout.write(summary_table(summary))
        if summary.get("fly"):  # --fly
            stdout.write(f"fly  {_fly().fly_line(summary['fly'])}\n")
    if result.stuck_at is not None:
        where = ", ".join(f"{c:.2f}" for c in result.stuck_at)
        stderr.write(f"error: {scenario.source}: {result.planner} is stuck in a local minimum at ({where})\n")
        return ExitCode.FAILED
    if not report.ok:
        if proven_impossible(scenario):  # not the planner's failure: no path exists
            stderr.write(f"error: {impossible_world(scenario)}\n")
            return ExitCode.BAD_INPUT
        more = f" (and {len(report.violations) - 1} more)" if len(report.violations) > 1 else ""
        stderr.write(f"error: {scenario.source}: no valid path: {report.first()}{more}\n")
        return ExitCode.FAILED
    if export_error is not None:
        stderr.write(f"error: {export_error}\n")
        return ExitCode.FAILED
    if upload_error is not None:
        stderr.write(f"error: {upload_error}\n")
        return ExitCode.FAILED
    if summary.get("fly") and _fly().fly_problem(summary["fly"]):  # --fly: the flown track was rejected
        stderr.write(f"error: {scenario.source}: {_fly().fly_problem(summary['fly'])}\n")
        return ExitCode.FAILED
    return ExitCode.OK
