"""``uavpath-mission sweep``: the real command on real dask LocalClusters (2 worker processes).

One sweep on the command's own local cluster, one on a cluster started here and reached with
``--scheduler``; both are 2 planners x 2 settings x 2 seeds of the exact 2-D scenario.
"""

import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from distributed import Client, LocalCluster

from uavpath_mission.cli import sweep_cmd
from uavpath_mission.cli.main import main
from uavpath_mission.cli.study import reference_of
from uavpath_mission.cli.sweep_grid import COLUMNS, read_csv_table, sort_key
from uavpath_mission.scenario.load import load_scenario

FIG08 = Path(__file__).parents[2] / "missions" / "fig08_circles_2d.toml"
ALGORITHMS = ("boa", "pso")
POPULATIONS = (10, 20)
ITERATIONS = 15
SEEDS = (1, 2)
BUDGET = 400
SWEEP = [str(FIG08), "--algorithms", ",".join(ALGORITHMS), "--seeds", str(len(SEEDS)),
         "--grid", f"population={','.join(map(str, POPULATIONS))}", "--grid", f"iterations={ITERATIONS}"]


def run_cli(*argv):
    out, err = io.StringIO(), io.StringIO()
    return main(list(argv), stdout=out, stderr=err), out.getvalue(), err.getvalue()


def plan_json(algorithm, seed, population):
    code, out, err = run_cli("plan", str(FIG08), "--algorithm", algorithm, "--seed", str(seed),
                             "--population", str(population), "--iterations", str(ITERATIONS), "--json")
    assert code in (0, 1), err
    return json.loads(out)


def without_runtime(rows):
    return [{k: v for k, v in r.items() if k != "runtime_s"} for r in rows]


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """The sweep on the command's own local cluster, with --json and --plot."""
    for algorithm in ALGORITHMS:  # the kernels are in the disk cache before any worker starts
        plan_json(algorithm, 1, POPULATIONS[0])
    folder = tmp_path_factory.mktemp("sweep")
    table, plot = folder / "runs.csv", folder / "runs.png"
    code, out, err = run_cli("sweep", *SWEEP, "--workers", "2", "--out", str(table), "--plot", str(plot), "--json")
    assert code == 0, err
    return {"summary": json.loads(out), "rows": read_csv_table(table), "plot": plot, "stderr": err}


def worker_cache_stats():
    """A function for the workers (defined here so cloudpickle ships it by value: they cannot
    import tests/): Numba's disk-cache hits and misses of the kernels that process has used."""

    def stats():
        import sys

        from numba.core.registry import CPUDispatcher

        hits = misses = 0
        for name, module in list(sys.modules.items()):
            if not name.startswith("uavpath_mission.core."):
                continue
            for obj in vars(module).values():
                if isinstance(obj, CPUDispatcher) and obj.signatures:
                    hits += sum(obj.stats.cache_hits.values())
                    misses += sum(obj.stats.cache_misses.values())
        return {"hits": hits, "misses": misses}

    return stats


@pytest.fixture(scope="module")
def remote(local, tmp_path_factory):
    """The same sweep on a cluster started here (scheduler on 127.0.0.1), through --scheduler."""
    folder = tmp_path_factory.mktemp("remote")
    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster) as client:
        address = cluster.scheduler_address
        table = folder / "runs.csv"
        code, out, err = run_cli("sweep", *SWEEP, "--scheduler", address, "--out", str(table))
        assert code == 0, err
        parquet = None
        try:
            import pyarrow.parquet as pq
        except ImportError:
            pass
        else:
            target = folder / "runs.parquet"
            code, _, err = run_cli("sweep", *SWEEP, "--scheduler", address, "--out", str(target), "--json")
            assert code == 0, err
            parquet = pq.read_table(target).to_pylist()
        budget = folder / "budget.csv"
        code, _, err = run_cli("sweep", str(FIG08), "--algorithms", "boa", "--seeds", "2",
                               "--grid", f"evaluations={BUDGET}", "--scheduler", address, "--out", str(budget))
        assert code == 0, err
        stats = client.run(worker_cache_stats())
    return {"address": address, "stdout": out, "rows": read_csv_table(table), "parquet": parquet, "cache": stats,
            "budget": read_csv_table(budget)}


def test_the_table_has_one_row_per_task_in_a_fixed_order(local):
    rows = local["rows"]
    assert len(rows) == len(ALGORITHMS) * len(POPULATIONS) * len(SEEDS)
    assert tuple(rows[0]) == COLUMNS
    assert {(r["algorithm"], r["population"], r["seed"]) for r in rows} == {
        (a, p, s) for a in ALGORITHMS for p in POPULATIONS for s in SEEDS}
    assert rows == sorted(rows, key=sort_key)
    scenario = load_scenario(FIG08)
    for r in rows:
        assert r["scenario"] == scenario.name and r["iterations"] == ITERATIONS
        assert r["waypoints"] == scenario.planner.max_waypoints and r["evaluation_budget"] is None
        assert r["status"] in ("exact", "infeasible") and r["evaluations"] > 0 and r["runtime_s"] >= 0
    assert local["plot"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert local["summary"]["plots"] == [str(local["plot"])]
    assert local["stderr"] == ""  # no log noise from the cluster


def test_gaps_are_taken_against_the_exact_reference(local):
    ref = reference_of(load_scenario(FIG08))
    assert ref.exact
    for r in local["rows"]:
        assert r["reference_m"] == ref.length_m
        if r["valid"]:
            assert r["gap_pct"] == pytest.approx((r["length_m"] / ref.length_m - 1) * 100, abs=1e-12)
            assert r["length_m"] >= ref.length_m - 1e-6  # nothing valid beats the exact optimum
        else:
            assert r["gap_pct"] is None
    s = local["summary"]
    assert s["scenarios"][0]["reference"]["length_m"] == ref.length_m
    assert len(s["settings"]) == len(ALGORITHMS) * len(POPULATIONS)
    for setting in s["settings"]:
        gaps = [r["gap_pct"] for r in local["rows"] if r["valid"] and r["algorithm"] == setting["algorithm"]
                and r["population"] == setting["population"]]
        assert setting["seeds"] == len(SEEDS)
        assert setting["gap_pct"]["median"] == (pytest.approx(float(np.median(gaps))) if gaps else None)


@pytest.mark.parametrize("algorithm, population, seed", [("boa", 20, 2), ("pso", 10, 1)])
def test_a_row_is_what_plan_gives_for_the_same_seed_and_settings(local, algorithm, population, seed):
    row = next(r for r in local["rows"]
               if (r["algorithm"], r["population"], r["seed"]) == (algorithm, population, seed))
    p = plan_json(algorithm, seed, population)
    assert row["cost"] == p["cost"]  # bit for bit, in another process
    assert (row["length_m"], row["evaluations"], row["status"]) == (p["length_m"], p["evaluations"], p["status"])


def test_a_second_run_on_another_cluster_gives_the_same_table(local, remote):
    assert without_runtime(remote["rows"]) == without_runtime(local["rows"])
    if remote["parquet"] is not None:
        assert without_runtime(remote["parquet"]) == without_runtime(local["rows"])


def test_scheduler_option_runs_on_that_cluster(remote):
    lines = remote["stdout"].splitlines()
    assert "2 worker(s)" in lines[0] and remote["address"] in lines[0]
    assert sum(line.split()[:1] in (["boa"], ["pso"]) for line in lines) == len(ALGORITHMS) * len(POPULATIONS)
    assert lines[-1].startswith("table written to ")


def test_an_evaluation_budget_runs_as_compare_evaluations(remote):
    code, out, err = run_cli("compare", str(FIG08), "--algorithms", "boa", "--seeds", "2",
                             "--evaluations", str(BUDGET), "--json")
    assert code == 0, err
    runs = json.loads(out)["algorithms"]["boa"]["runs"]
    rows = remote["budget"]
    assert [(r["seed"], r["iterations"], r["evaluation_budget"]) for r in rows] == [(1, None, BUDGET), (2, None, BUDGET)]
    assert [(r["cost"], r["evaluations"]) for r in rows] == [(r["cost"], r["evaluations"]) for r in runs]


def test_workers_load_the_kernels_from_the_disk_cache(remote):
    assert len(remote["cache"]) == 2
    for worker, stats in remote["cache"].items():
        assert stats["hits"] > 0 and stats["misses"] == 0, (worker, stats)


@pytest.mark.parametrize("argv, fragment", [
    (["--grid", "colour=1,2"], "colour"),
    (["--grid", "population=abc"], "population"),
    (["--grid", "population=2"], "population"),
    (["--grid", "waypoints"], "waypoints"),
    (["--grid", "iterations=5", "--grid", "iterations=6"], "iterations"),
    (["--grid", "iterations=5", "--grid", "evaluations=500"], "iterations"),
])
def test_a_bad_grid_exits_2_with_one_line_naming_the_key(tmp_path, argv, fragment):
    code, out, err = run_cli("sweep", str(FIG08), "--out", str(tmp_path / "t.csv"), *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and fragment in err
    assert not (tmp_path / "t.csv").exists()


@pytest.mark.parametrize("argv, fragment", [
    (["--out", "t.txt"], ".csv"),
    (["--out", "t.csv", "--scheduler", "tcp://127.0.0.1:8786", "--workers", "2"], "--workers"),
    (["--out", "t.csv", "--scheduler", "http://x"], "--scheduler"),
    (["--out", "t.csv", "--algorithms", "boa,rrt"], "rrt"),
])
def test_bad_options_exit_2_with_one_line(argv, fragment):
    code, out, err = run_cli("sweep", str(FIG08), *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and fragment in err


def test_without_dask_the_error_names_the_extra(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed now raises ImportError
    code, out, err = run_cli("sweep", str(FIG08), "--out", str(tmp_path / "t.csv"))
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "uavpath-mission[sweep]" in err


def test_an_unreachable_scheduler_fails_in_one_line(monkeypatch, tmp_path):
    import socket

    with socket.socket() as s:  # a port on 127.0.0.1 that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(sweep_cmd, "CONNECT_TIMEOUT_S", 1.0)
    code, out, err = run_cli("sweep", str(FIG08), "--out", str(tmp_path / "t.csv"),
                             "--scheduler", f"tcp://127.0.0.1:{port}")
    assert code == 1 and out == ""
    assert len(err.strip().splitlines()) == 1 and f"127.0.0.1:{port}" in err


def test_an_impossible_world_stops_the_sweep_in_one_line(tmp_path):
    text = FIG08.read_text()
    walled = tmp_path / "walled.toml"
    walled.write_text(text + '\n[[obstacles]]\ntype = "rectangle"\nname = "wall"\nmin = [19.0, -3.0]\nmax = [21.0, 43.0]\n')
    table = tmp_path / "runs.csv"
    # A process of its own: the workers' logs go to the real stderr, which must hold one line.
    proc = subprocess.run([sys.executable, "-m", "uavpath_mission", "sweep", str(walled), "--algorithms", "boa",
                           "--seeds", "1", "--workers", "1", "--out", str(table)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.startswith(f"error: {walled}: impossible world: ") and proc.stderr.count("\n") == 1, proc.stderr
    assert not table.exists()
