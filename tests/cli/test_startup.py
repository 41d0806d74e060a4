"""Start-up: a command imports only what it needs (benchmarks/startup.py has the timings).

Each check runs the command in a fresh interpreter and reads ``sys.modules`` afterwards, since
this test process has imported everything already.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from uavpath_mission.cli.main import COMMANDS, build_parser, main

MISSIONS = Path(__file__).parents[2] / "missions"

_PROBE = """
import contextlib, io, json, sys
from uavpath_mission.cli.main import main
out = io.StringIO()
try:
    with contextlib.redirect_stdout(out):
        code = main(sys.argv[1:], stdout=out, stderr=out)
except SystemExit as exc:
    code = exc.code
print(json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""
OPTIONAL = {"pymavlink", "mavsdk", "matplotlib", "dask", "distributed"}


def imported_by(*argv: str) -> tuple[int, set[str]]:
    """(exit code, every module imported) of ``uavpath-mission ARGV`` in a new interpreter."""
    done = subprocess.run([sys.executable, "-c", _PROBE, *argv], capture_output=True, text=True, check=True)
    result = json.loads(done.stdout.strip().splitlines()[-1])
    return result["code"], set(result["modules"])


def tops(modules: set[str]) -> set[str]:
    return {m.split(".")[0] for m in modules}


def test_help_imports_no_numeric_or_link_library():
    code, modules = imported_by("--help")
    assert code == 0
    assert not tops(modules) & ({"numpy", "numba", "llvmlite", "pyproj"} | OPTIONAL)
    assert not {m for m in modules if m.startswith("uavpath_mission.") and m.endswith("_cmd")}


def test_plan_help_loads_no_kernel():
    code, modules = imported_by("plan", "--help")
    assert code == 0
    assert not tops(modules) & ({"numba", "llvmlite"} | OPTIONAL)


@pytest.mark.slow
def test_plan_imports_only_its_planner_and_no_link_library():
    code, modules = imported_by("plan", str(MISSIONS / "fig08_circles_2d.toml"), "--iterations", "10",
                                "--population", "20")
    assert code == 0  # planned, validated and reported
    assert not tops(modules) & OPTIONAL
    assert "uavpath_mission.core.boa" in modules
    other_planners = {f"uavpath_mission.{layer}.{name}" for layer in ("core", "planning")
                      for name in ("aco", "apf", "pso")}
    assert not modules & other_planners
    assert "uavpath_mission.planning.optimum" not in modules  # the reference optimum is compare's
    assert not {m for m in modules if m.startswith(("uavpath_mission.sim", "uavpath_mission.cli.fly_cmd"))}
    # When no valid path is found, a 2-D world's exact search decides whether the world is impossible.
    code, modules = imported_by("plan", str(MISSIONS / "fig08_circles_2d.toml"), "--iterations", "2",
                                "--population", "6")
    assert code == 1 and "uavpath_mission.planning.optimum" in modules


def test_the_short_listing_is_the_full_one():
    """``--help`` lists every command with the help line its own module gives it."""
    assert build_parser([]).format_help() == build_parser().format_help()


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_command_has_its_options(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: uavpath-mission {command} ")


def test_an_unknown_command_is_a_usage_error(capsys):
    assert main(["nonsense"]) == 2
    assert "invalid choice: 'nonsense'" in capsys.readouterr().err
