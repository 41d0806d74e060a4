"""``uavpath-mission sweep SCENARIO...``: scenario x algorithm x seed x parameter grid on Dask, to a table.

Each task is one run of ``compare`` (``sweep_grid.run_task``), executed in a worker process of a
local ``dask.distributed`` cluster (127.0.0.1 only, no dashboard) or, with ``--scheduler``, of an
existing cluster. Every scenario is shipped to the workers once and its reference optimum is
computed once, as one task of its own; gaps are taken against it when the rows come back. The
rows are sorted, so the table depends on the tasks only, never on scheduling.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import re
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

from ..errors import InputError, UavpathError
from ..planning.registry import PLANNERS
from ..scenario.load import load_scenario
from .args import check_plot_target, positive_int
from .compare_cmd import _aggregate, _algorithms
from .exit_codes import ExitCode
from .progress import ProgressBar
from .study import reference_of
from .sweep_grid import (
    GRID_LIMITS,
    PARAMETER_COLUMNS,
    build_tasks,
    check_table_target,
    grid_item,
    group_by_setting,
    merge_grid,
    run_task,
    setting_label,
    with_gap,
    write_table,
)

EXTRA = "sweep"
CONNECT_TIMEOUT_S = 10.0
MAX_LOCAL_WORKERS = 256
_ADDRESS = re.compile(r"^(tcp://)?[^\s/:]+:\d{1,5}$")


def add_parser(sub) -> None:
    p = sub.add_parser("sweep", help="run scenarios x planners x seeds x parameter grids on Dask, to a table")
    p.add_argument("scenario", nargs="+", help="scenario files (missions/*.toml)")
    p.add_argument("--algorithms", default=",".join(PLANNERS), type=_algorithms,
                   help=f"comma-separated planners (default: {','.join(PLANNERS)})")
    p.add_argument("--seeds", type=positive_int(1, 10_000), default=10, metavar="N", help="seeds 1..N (default 10)")
    p.add_argument("--grid", action="append", type=grid_item, metavar="KEY=A,B,...",
                   help=f"values of one parameter (repeat for each); KEY is {', '.join(GRID_LIMITS)}; "
                        "unswept parameters keep the scenario's value")
    p.add_argument("--out", type=Path, required=True, metavar="FILE",
                   help="the table of runs: .csv, or .parquet (needs pyarrow)")
    p.add_argument("--plot", type=Path, metavar="FILE",
                   help="convergence and best paths per algorithm and setting (PNG, SVG, PDF; one per scenario)")
    p.add_argument("--scheduler", type=_address, metavar="tcp://HOST:PORT",
                   help="run on this dask.distributed scheduler (default: a local cluster on 127.0.0.1)")
    p.add_argument("--workers", type=positive_int(1, MAX_LOCAL_WORKERS), metavar="N",
                   help="worker processes of the local cluster (default: one per CPU, at most one per run)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=run)


def _address(text: str) -> str:
    if not _ADDRESS.match(text):
        raise argparse.ArgumentTypeError(f"expected tcp://HOST:PORT, got {text!r}")
    return text if text.startswith("tcp://") else f"tcp://{text}"


def _distributed():
    """``dask.distributed``, or a one-line error naming the extra that provides it."""
    try:
        import dask  # noqa: F401
        import distributed
    except ImportError:
        raise InputError(f"sweep needs dask and distributed, the optional extra '{EXTRA}': "
                         f"pip install 'uavpath-mission[{EXTRA}]'") from None
    return distributed


def run(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> ExitCode:
    distributed = _distributed()
    grid = merge_grid(args.grid)
    check_table_target(args.out)
    check_plot_target(args.plot)
    if args.scheduler is not None and args.workers is not None:
        raise InputError("--workers: only for the local cluster; the cluster at --scheduler has its own workers")
    scenarios = {}
    for source in args.scenario:
        s = load_scenario(source)
        if s.name in scenarios:
            raise InputError(f"{source}: scenario name {s.name!r} is also the name of {scenarios[s.name].source}")
        scenarios[s.name] = s
    seeds = list(range(1, args.seeds + 1))
    tasks = build_tasks(list(scenarios.values()), args.algorithms, seeds, grid)

    started = time.perf_counter()
    bar = ProgressBar(stderr, f"sweep {len(tasks)} runs")
    rows: list[dict[str, Any]] = []
    with _client(distributed, args, len(tasks)) as (client, where):
        n_workers = len(client.scheduler_info()["workers"])
        shipped = {name: client.scatter(s) for name, s in scenarios.items()}
        ref_futures = {name: client.submit(reference_of, f) for name, f in shipped.items()}
        futures = [client.submit(run_task, shipped[t.scenario], t) for t in tasks]
        # Waited for first, while the runs go on: an impossible world stops the sweep before its
        # runs rather than after them.
        references = {name: f.result() for name, f in ref_futures.items()}
        best = math.inf
        try:
            for future in distributed.as_completed(futures, loop=client.loop):
                rows.append(future.result())
                best = min(best, rows[-1]["cost"])
                bar(len(rows), len(tasks), best)
        finally:
            bar.close()
    runtime_s = time.perf_counter() - started

    rows = [with_gap(r, references[r["scenario"]].length_m) for r in rows]
    groups = group_by_setting(rows)
    rows = [r for runs in groups.values() for r in runs]
    write_table(args.out, rows)
    plots = _plots(args.plot, scenarios, references, groups) if args.plot is not None else []

    summary = {
        "scenarios": [{"name": name, "source": s.source, "reference": _reference(references[name])}
                      for name, s in scenarios.items()],
        "algorithms": args.algorithms,
        "seeds": seeds,
        "grid": {k: list(v) for k, v in grid.items()},
        "tasks": len(tasks),
        "cluster": {"scheduler": where, "workers": n_workers, "local": args.scheduler is None},
        "runtime_s": round(runtime_s, 3),
        "out": str(args.out),
        "plots": plots,
        "settings": [_setting(runs, references[runs[0]["scenario"]].length_m) for runs in groups.values()],
    }
    stdout.write(json.dumps(summary) + "\n" if args.json else _table(summary))
    return ExitCode.OK


@contextmanager
def _client(distributed, args: argparse.Namespace, n_tasks: int):
    """A Client of the cluster at ``--scheduler``, or of a local one torn down on the way out."""
    if args.scheduler is not None:
        try:
            client = distributed.Client(args.scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise UavpathError(f"--scheduler {args.scheduler}: cannot connect: {_one_line(exc)}") from None
        with client:
            try:
                client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
            except TimeoutError:
                raise UavpathError(f"--scheduler {args.scheduler}: no worker joined within "
                                   f"{CONNECT_TIMEOUT_S:g} s") from None
            yield client, args.scheduler
        return
    n_workers = args.workers or max(1, min(os.cpu_count() or 1, n_tasks))
    # One thread per worker process, and Numba's parallel loops on one thread too: the workers
    # are the parallelism. Kernels load from the on-disk cache shared with this process.
    with distributed.LocalCluster(n_workers=n_workers, processes=True, threads_per_worker=1, host="127.0.0.1",
                                  # A failed task is reported once, in one line, from its future's
                                  # result: the workers' "Compute Failed" log would repeat it with a
                                  # traceback.
                                  dashboard_address=None, silence_logs=logging.CRITICAL,
                                  env={"NUMBA_NUM_THREADS": "1"}) as cluster, \
            distributed.Client(cluster, set_as_default=False) as client:
        yield client, cluster.scheduler_address


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _reference(ref) -> dict[str, Any]:
    return {"length_m": ref.length_m, "method": ref.method, "exact": ref.exact}


def _setting(runs: list[dict[str, Any]], reference_m: float) -> dict[str, Any]:
    """One (scenario, algorithm, parameter set) over its seeds, in compare's terms."""
    first = runs[0]
    agg = {k: v for k, v in _aggregate(runs, reference_m).items() if k != "runs"}
    return {"scenario": first["scenario"], "algorithm": first["algorithm"],
            **{c: first[c] for c in PARAMETER_COLUMNS}, "seeds": len(runs), **agg}


def _plots(target: Path, scenarios, references, groups) -> list[str]:
    """compare's figure for each scenario, one curve and one best path per algorithm and setting."""
    from .plots import comparison_figure  # matplotlib only when a plot is asked for

    written = []
    for name, scenario in scenarios.items():
        mine = [rs for rs in groups.values() if rs[0]["scenario"] == name]
        # Name a curve by its planner and the parameters that vary in this sweep.
        swept = [c for c in PARAMETER_COLUMNS if len({rs[0][c] for rs in mine}) > 1]
        runs = {" ".join([rs[0]["algorithm"], *setting_label(rs[0], swept)]): rs for rs in mine}
        path = target if len(scenarios) == 1 else target.with_name(f"{target.stem}-{name}{target.suffix}")
        written.append(str(comparison_figure(path, scenario, runs, references[name])))
    return written


def _table(s: dict[str, Any]) -> str:
    c = s["cluster"]
    n_settings = len({tuple(x[k] for k in PARAMETER_COLUMNS) for x in s["settings"]})
    lines = [(f"sweep: {len(s['scenarios'])} scenario(s) x {len(s['algorithms'])} planner(s) x {n_settings} "
              f"setting(s) x {len(s['seeds'])} seed(s) = {s['tasks']} runs on {c['workers']} worker(s) "
              f"({'local' if c['local'] else c['scheduler']}) in {s['runtime_s']:.1f} s"),
             "gaps over the valid runs; against an upper bound a gap can be negative"]
    budget = any(x["evaluation_budget"] is not None for x in s["settings"])
    for sc in s["scenarios"]:
        ref = sc["reference"]
        lines.append(f"{sc['name']}: reference {ref['length_m']:.3f} m ({ref['method']})")
        lines.append(f"  {'planner':8} {'population':>10} {'iterations' if not budget else 'evaluations':>11} "
                     f"{'waypoints':>9} {'median gap':>10} {'best':>8} {'valid':>6} {'median s':>9}")
        for x in s["settings"]:
            if x["scenario"] != sc["name"]:
                continue
            g = {k: (f"{v:.2f}%" if v is not None else "-") for k, v in x["gap_pct"].items()}
            second = x["evaluation_budget"] if budget else x["iterations"]
            lines.append(f"  {x['algorithm']:8} {x['population']:>10} {second:>11} {x['waypoints']:>9} "
                         f"{g['median']:>10} {g['best']:>8} {x['collision_free_rate']:>6.0%} "
                         f"{x['runtime_s']['median']:>9.3f}")
    lines.append(f"table written to {s['out']}")
    lines += [f"plot written to {p}" for p in s["plots"]]
    return "\n".join(lines) + "\n"
