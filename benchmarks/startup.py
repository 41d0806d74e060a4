"""Start-up of the command line: ``uavpath-mission plan`` with an empty and a warm Numba cache.

    .venv/bin/python benchmarks/startup.py [--warm 5] [--cold 3] [--scenario NAME ...] [--threads N]
                                          [--src DIR] [--out benchmarks/results/startup.md]

Every timing is one fresh process of the installed console script (``uavpath-mission`` next to
this interpreter; ``python -m uavpath_mission`` if there is none), so interpreter start-up and
every import are included. The wall time is measured around ``subprocess.run``.

* **cold**: ``NUMBA_CACHE_DIR`` points at a new, empty temporary folder for every run, so every
  kernel the command needs is compiled. ``core/_jit.py`` leaves ``NUMBA_CACHE_DIR`` alone when it
  is set, and with it set Numba reads and writes no other cache (not ``core/__pycache__``, not a
  user-wide one). Python's own bytecode (``.pyc``) is kept, as after any install.
* **warm**: one such temporary folder per scenario, filled by one untimed run, then timed.

It also reports ``uavpath-mission --help`` and ``uavpath-mission plan --help`` (and whether they
import Numba or pymavlink), ``python -X importtime`` top offenders of a warm ``plan``, and which
heavy packages a warm ``plan`` imports. ``--threads N`` sets ``NUMBA_NUM_THREADS`` (default:
Numba's, one per CPU). ``--src DIR`` times another source tree (put first on ``PYTHONPATH``),
e.g. ``git worktree add /tmp/base <commit>`` then ``--src /tmp/base/src``, for a before/after
on the same machine and load. Medians are reported with the min-max range; the 1-minute load average is
recorded before every timed run, because the machine is shared.

Goal (issue 7, item 3): ``plan`` on a shipped scenario <= 2 s wall warm, <= 60 s cold.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "startup.md"
NOTES = "<!-- notes: kept when the tables above are regenerated -->"
WARM_GOAL_S = 2.0
COLD_GOAL_S = 60.0
HEAVY = ("numpy", "numba", "llvmlite", "scipy", "pyproj", "pymavlink", "serial", "mavsdk", "matplotlib", "dask",
         "distributed", "yaml")

_PROBE = """
import json, sys
from uavpath_mission.cli.main import main
try:
    main({argv!r})
except SystemExit:
    pass
print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}})), file=sys.stderr)
"""


def command() -> list[str]:
    script = Path(sys.executable).parent / "uavpath-mission"
    return [str(script)] if script.exists() else [sys.executable, "-m", "uavpath_mission"]


def load1() -> float:
    return float(Path("/proc/loadavg").read_text().split()[0])


BASE_ENV = dict(os.environ)


def env_with(cache: Path | None, threads: int | None) -> dict[str, str]:
    env = dict(BASE_ENV)
    env.pop("NUMBA_CACHE_DIR", None)
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = str(cache)
    if threads is not None:
        env["NUMBA_NUM_THREADS"] = str(threads)
    return env


def timed(args: list[str], env: dict[str, str]) -> tuple[float, float, str]:
    """(wall seconds, load before, stdout) of one run; a failed run stops the benchmark."""
    load = load1()
    t = time.perf_counter()
    done = subprocess.run(args, env=env, check=False, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(args)} exited {done.returncode}:\n{done.stderr}")
    return wall, load, done.stdout


def plan_args(scenario: str) -> list[str]:
    return command() + ["plan", str(MISSIONS / f"{scenario}.toml"), "--json"]


def stats(xs: list[float]) -> dict[str, float]:
    return {"median": statistics.median(xs), "min": min(xs), "max": max(xs), "n": len(xs)}


def bench_scenario(scenario: str, n_warm: int, n_cold: int, threads: int | None, scratch: Path) -> dict:
    cold, cold_load = [], []
    for i in range(n_cold):
        cache = scratch / f"{scenario}-cold-{i}"
        cache.mkdir()
        wall, load, _ = timed(plan_args(scenario), env_with(cache, threads))
        cold.append(wall)
        cold_load.append(load)
        shutil.rmtree(cache)
    cache = scratch / f"{scenario}-warm"
    cache.mkdir()
    timed(plan_args(scenario), env_with(cache, threads))  # fills the cache
    warm, warm_load, planning = [], [], []
    for _ in range(n_warm):
        wall, load, out = timed(plan_args(scenario), env_with(cache, threads))
        warm.append(wall)
        warm_load.append(load)
        planning.append(json.loads(out)["runtime_s"])
    overhead = [w - p for w, p in zip(warm, planning)]
    return {"scenario": scenario, "cold": stats(cold), "warm": stats(warm), "planning": stats(planning),
            "overhead": stats(overhead), "load": stats(cold_load + warm_load), "cache": cache}


def bench_help(argv: list[str], n: int) -> dict:
    walls = [timed(command() + argv, env_with(None, None))[0] for _ in range(n)]
    probe = subprocess.run([sys.executable, "-c", _PROBE.format(argv=argv)], check=False, capture_output=True, text=True,
                           cwd=ROOT, env=env_with(None, None))
    imported = json.loads(probe.stderr.strip().splitlines()[-1])
    return {"argv": argv, "wall": stats(walls), "heavy": [m for m in HEAVY if m in imported]}


def plan_imports(scenario: str, cache: Path) -> list[str]:
    probe = subprocess.run([sys.executable, "-c", _PROBE.format(argv=["plan", str(MISSIONS / f"{scenario}.toml")])],
                           check=False, capture_output=True, text=True, cwd=ROOT, env=env_with(cache, None))
    imported = json.loads(probe.stderr.strip().splitlines()[-1])
    return [m for m in HEAVY if m in imported]


_IMPORTTIME = re.compile(r"^import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)$")


def import_times(scenario: str, cache: Path, repeats: int = 3) -> dict:
    """``-X importtime`` of a warm ``plan``: the best of ``repeats`` runs, per module."""
    runs = []
    for _ in range(repeats):
        done = subprocess.run([sys.executable, "-X", "importtime", "-m", "uavpath_mission", "plan",
                               str(MISSIONS / f"{scenario}.toml")], check=False, capture_output=True, text=True, cwd=ROOT,
                              env=env_with(cache, None))
        rows = {}
        for line in done.stderr.splitlines():
            m = _IMPORTTIME.match(line)
            if m:
                rows[m.group(4)] = (int(m.group(1)) / 1e3, int(m.group(2)) / 1e3, len(m.group(3)) // 2)
        runs.append(rows)
    best = min(runs, key=lambda r: sum(v[0] for v in r.values()))
    total = sum(v[0] for v in best.values())
    # Each module's self time, summed by top-level package (a package's submodules may be imported
    # long after it, e.g. Numba's when the first kernel loads, so its top entry would miss them).
    packages: dict[str, float] = {}
    for name, (own, _, _) in best.items():
        top = name.split(".")[0]
        packages[top] = packages.get(top, 0.0) + own
    ours = sorted(((name, s) for name, (s, _, _) in best.items() if name.startswith("uavpath_mission")),
                  key=lambda x: -x[1])
    top_cum = sorted(((name, cum) for name, (_, cum, _) in best.items()), key=lambda x: -x[1])
    return {"total_ms": total, "packages": sorted(packages.items(), key=lambda x: -x[1])[:12], "ours": ours[:8],
            "top_cum": top_cum[:15]}


def fmt(s: dict) -> str:
    return f"{s['median']:.2f} ({s['min']:.2f}-{s['max']:.2f})"


def machine() -> str:
    cpu = "?"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
    import numba  # only for the versions
    import numpy

    return (f"{platform.node()}: {cpu}, {os.cpu_count()} CPUs, {platform.system()} {platform.release()}; "
            f"Python {platform.python_version()}, NumPy {numpy.__version__}, Numba {numba.__version__}")


def report(rows: list[dict], helps: list[dict], imports: dict, heavy: list[str], args, started: str,
           loads: tuple[float, float]) -> str:
    cmd = " ".join(Path(c).name if i == 0 else c for i, c in enumerate(command()))
    warm_ok = all(r["warm"]["median"] <= WARM_GOAL_S for r in rows)
    cold_ok = all(r["cold"]["median"] <= COLD_GOAL_S for r in rows)
    threads = os.environ.get("NUMBA_NUM_THREADS") if args.threads is None else str(args.threads)
    lines = [
        "# Start-up: `uavpath-mission plan` with an empty and a warm Numba cache",
        "",
        f"- machine: {machine()}",
        f"- date: {started}",
        (f"- load (1-min average, /proc/loadavg): {loads[0]:.2f} at the start, {loads[1]:.2f} at the end; "
         "per-scenario medians below"),
        f"- command: `.venv/bin/python benchmarks/startup.py --warm {args.warm} --cold {args.cold}"
        + (f" --threads {args.threads}" if args.threads is not None else "")
        + (f" --src {args.src}" if args.src is not None else "") + "`",
        (f"- each run: `{cmd} plan missions/NAME.toml --json` in a fresh process; NUMBA_NUM_THREADS="
         f"{threads or 'unset (one thread per CPU)'}"),
        (f"- cold: {args.cold} runs, each with `NUMBA_CACHE_DIR` at a new empty folder; warm: {args.warm} runs "
         "after one untimed run filled the cache"),
        ("- seconds, median (min-max); *plan()* is the summary's `runtime_s` (the planner run, including "
         "loading its kernels); *rest* = warm wall - plan(): interpreter, imports, scenario, problem, "
         "validation, export, exit. Numba's one-time start-up (about 0.3 s, on the first kernel called) is in "
         "plan(), except for fig12, whose problem (the terrain's broad phase) calls a kernel first"),
        "",
        "| scenario | cold wall | warm wall | warm plan() | warm rest | load | warm <= 2 s | cold <= 60 s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['scenario']} | {fmt(r['cold'])} | {fmt(r['warm'])} | {fmt(r['planning'])} | "
                     f"{fmt(r['overhead'])} | {r['load']['median']:.2f} | "
                     f"{'yes' if r['warm']['median'] <= WARM_GOAL_S else 'NO'} | "
                     f"{'yes' if r['cold']['median'] <= COLD_GOAL_S else 'NO'} |")
    lines += ["", (f"Goals met: warm <= {WARM_GOAL_S:g} s: **{'yes' if warm_ok else 'no'}**; "
                   f"cold <= {COLD_GOAL_S:g} s: **{'yes' if cold_ok else 'no'}**."), "",
              "## Help", "", "| command | wall | heavy packages imported |", "|---|---|---|"]
    for h in helps:
        lines.append(f"| `uavpath-mission {' '.join(h['argv'])}` | {fmt(h['wall'])} | "
                     f"{', '.join(h['heavy']) or 'none'} |")
    lines += ["", f"## Imports of a warm `plan` ({rows[0]['scenario']})", "",
              f"Heavy packages imported: {', '.join(heavy) or 'none'}.", "",
              f"`python -X importtime` (best of 3), all imports: {imports['total_ms']:.0f} ms.", "",
              "| package (self times of all its modules, top 12) | ms |", "|---|---|"]
    lines += [f"| {name} | {ms:.0f} |" for name, ms in imports["packages"]]
    lines += ["", "| module (cumulative, top 15) | ms |", "|---|---|"]
    lines += [f"| {name} | {ms:.0f} |" for name, ms in imports["top_cum"]]
    lines += ["", "| uavpath_mission module (self) | ms |", "|---|---|"]
    lines += [f"| {name} | {ms:.1f} |" for name, ms in imports["ours"]]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--warm", type=int, default=5, help="timed runs with a warm cache (default 5)")
    ap.add_argument("--cold", type=int, default=3, help="timed runs with an empty cache (default 3)")
    ap.add_argument("--scenario", action="append", help="missions/NAME.toml (default: all shipped)")
    ap.add_argument("--threads", type=int, help="NUMBA_NUM_THREADS for the plan runs")
    ap.add_argument("--src", type=Path, help="time this source tree (its src/ folder) instead")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="Markdown report (default %(default)s)")
    args = ap.parse_args()
    if args.src is not None:
        BASE_ENV["PYTHONPATH"] = os.pathsep.join([str(args.src.resolve())] + (
            [BASE_ENV["PYTHONPATH"]] if BASE_ENV.get("PYTHONPATH") else []))
    scenarios = args.scenario or sorted(p.stem for p in MISSIONS.glob("*.toml"))
    started = dt.datetime.now().astimezone().isoformat(timespec="seconds")
    load_start = load1()
    with tempfile.TemporaryDirectory(prefix="uavpath-startup-") as tmp:
        scratch = Path(tmp)
        helps = [bench_help(["--help"], args.warm), bench_help(["plan", "--help"], args.warm)]
        for h in helps:
            print(f"{' '.join(h['argv'])}: {fmt(h['wall'])} s, imports {h['heavy']}", flush=True)
        rows = []
        for name in scenarios:
            r = bench_scenario(name, args.warm, args.cold, args.threads, scratch)
            rows.append(r)
            print(f"{name}: cold {fmt(r['cold'])} s, warm {fmt(r['warm'])} s (plan() {fmt(r['planning'])}, "
                  f"rest {fmt(r['overhead'])}), load {r['load']['median']:.2f}", flush=True)
        imports = import_times(rows[0]["scenario"], rows[0]["cache"])
        heavy = plan_imports(rows[0]["scenario"], rows[0]["cache"])
    text = report(rows, helps, imports, heavy, args, started, (load_start, load1()))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.out.exists() and NOTES in args.out.read_text():  # hand-written notes below the marker stay
        text += "\n" + NOTES + args.out.read_text().split(NOTES, 1)[1]
    args.out.write_text(text)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
