"""``uavpath-mission plan`` end to end, through ``main(argv)`` and as a real process."""

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from uavpath_mission.cli.main import main

SMALL = """
name = "small"
dimensions = 3
start = [2.0, 2.0, 0.0]
goal = [28.0, 28.0, 20.0]

[home]
lat_deg = 47.397742
lon_deg = 8.545594
alt_amsl_m = 488.0

[bounds]
min = [0.0, 0.0, 0.0]
max = [30.0, 30.0, 30.0]

[[obstacles]]
type = "sphere"
name = "ball"
center = [15.0, 15.0, 10.0]
radius_m = 4.0

[planner]
population = 12
iterations = 30
max_waypoints = 3
"""

WALLED = SMALL.replace("""[planner]""", """[[obstacles]]
type = "box"
name = "wall"
min = [14.0, -5.0, -5.0]
max = [16.0, 35.0, 35.0]

[planner]""")


def run_cli(*argv):
    out, err = io.StringIO(), io.StringIO()
    code = main(list(argv), stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture
def small(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    return path


def test_json_summary_has_every_documented_key(small):
    code, out, err = run_cli("plan", str(small), "--json", "--seed", "3")
    assert code == 0, err
    s = json.loads(out)
    for key in ("algorithm", "seed", "cost", "length_m", "collision_length_m", "collisions", "op_used_m",
                "op_limit_m", "feasible", "runtime_s", "iterations", "convergence", "path", "files"):
        assert key in s
    assert s["algorithm"] == "boa" and s["seed"] == 3 and s["feasible"] is True
    assert s["path"][0] == [2.0, 2.0, 0.0] and s["path"][-1] == [28.0, 28.0, 20.0]
    assert len(s["convergence"]) == s["iterations"] == 30
    assert s["collisions"] == 0 and s["collision_length_m"] == 0.0
    assert s["files"] == []
    assert err == ""  # no progress bar when stderr is not a terminal


def test_apf_convergence_is_a_cost_history_in_strict_json(small):
    # APF has a path only when it stops: null until then, its path's cost at the end (it used to
    # report the distance left to the goal there, which compare drew as a cost).
    code, out, err = run_cli("plan", str(small), "--json", "--algorithm", "apf")
    assert code == 0, err
    s = json.loads(out, parse_constant=lambda c: pytest.fail(f"not JSON: {c}"))
    assert s["convergence"][-1] == pytest.approx(s["cost"], rel=1e-12)
    assert all(c is None for c in s["convergence"][:-1]) and len(s["convergence"]) == s["iterations"]


def test_options_override_the_scenario(small):
    # PSO spends exactly population x (iterations + 1) evaluations (BOA's throws add a varying number).
    code, out, _ = run_cli("plan", str(small), "--json", "--algorithm", "pso", "--iterations", "5", "--population", "6",
                           "--waypoints", "2")
    s = json.loads(out)
    assert code == 0 and s["algorithm"] == "pso" and s["iterations"] == 5 and s["evaluations"] == 6 * 6
    assert len(s["path"]) == 2 + 2 + 1  # start, take-off top, 2 points, goal


def test_same_seed_same_path_across_runs(small):
    a = json.loads(run_cli("plan", str(small), "--json", "--seed", "11")[1])
    b = json.loads(run_cli("plan", str(small), "--json", "--seed", "11")[1])
    assert a["path"] == b["path"]


def test_out_writes_the_path_file_listed_in_the_summary(small, tmp_path):
    out_dir = tmp_path / "out"
    code, out, _ = run_cli("plan", str(small), "--json", "--out", str(out_dir))
    s = json.loads(out)
    assert code == 0
    names = ["small.plan", "small.waypoints", "small.geojson", "small.path.json"]
    assert s["files"] == [str(out_dir / n) for n in names]
    written = json.loads((out_dir / "small.path.json").read_text())
    assert written["path"] == s["path"]
    assert sorted(p.name for p in out_dir.iterdir()) == sorted(names)  # no temporary left behind


def test_no_valid_path_exits_1_names_the_segment_and_writes_nothing(tmp_path):
    scenario = tmp_path / "walled.toml"
    scenario.write_text(WALLED)
    out_dir = tmp_path / "out"
    code, out, err = run_cli("plan", str(scenario), "--json", "--out", str(out_dir))
    assert code == 1
    assert json.loads(out)["feasible"] is False and json.loads(out)["files"] == []
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert str(scenario) in lines[0] and "segment" in lines[0] and "'wall'" in lines[0]
    assert not out_dir.exists()


def test_human_summary_names_the_result(small):
    code, out, _ = run_cli("plan", str(small))
    assert code == 0
    assert "validator accepts the path" in out and "boa / 1" in out


@pytest.mark.parametrize("argv, fragment", [
    (["plan"], "scenario"),
    (["plan", "x.toml", "--seed", "-1"], "--seed"),
    (["plan", "x.toml", "--iterations", "many"], "--iterations"),
    (["plan", "x.toml", "--algorithm", "rrt"], "--algorithm"),
    (["fly"], "fly"),
])
def test_bad_options_exit_2_with_one_line(argv, fragment):
    code, out, err = run_cli(*argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and fragment in err


def test_progress_bar_is_drawn_on_a_real_terminal(small):
    master, slave = os.openpty()
    with os.fdopen(slave, "w") as tty:
        code = main(["plan", str(small), "--json"], stdout=io.StringIO(), stderr=tty)
    drawn = os.read(master, 65536).decode()
    os.close(master)
    assert code == 0
    assert "[" + "#" * 30 + "] 30/30" in drawn and "best cost" in drawn


def test_runs_as_a_module_and_as_the_console_script(small):
    for cmd in ([sys.executable, "-m", "uavpath_mission"], [str(Path(sys.executable).with_name("uavpath-mission"))]):
        proc = subprocess.run([*cmd, "plan", str(small), "--json", "--iterations", "3"], capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        assert json.loads(proc.stdout)["iterations"] == 3


def test_missing_file_is_bad_input_without_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "uavpath_mission", "plan", str(tmp_path / "nope.toml")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "nope.toml" in proc.stderr


@pytest.mark.parametrize("argv, fragment", [
    (["--cells", "hexagon"], "--cells draws the decomposition on the figure: it needs --plot FILE"),
    (["--sim-speed", "5"], "--sim-speed sets the mock vehicle's clock: it needs --upload sim"),
    (["--sim-speed", "5", "--upload", "udpout:127.0.0.1:9"], "--sim-speed sets the mock vehicle's clock: it needs --upload sim"),
])
def test_options_that_would_do_nothing_are_refused(small, tmp_path, argv, fragment):
    code, out, err = run_cli("plan", str(small), "--out", str(tmp_path / "out"), *argv)
    assert code == 2 and out == "" and err == f"error: {fragment}\n"
    assert not (tmp_path / "out").exists()


def test_written_files_are_readable_by_others(small, tmp_path):
    out_dir = tmp_path / "out"
    assert run_cli("plan", str(small), "--out", str(out_dir))[0] == 0
    assert (out_dir / "small.path.json").stat().st_mode & 0o777 == 0o644


def test_apf_stuck_in_the_fig10_trap_exits_1_and_says_where():
    fig10 = Path(__file__).parents[2] / "missions" / "fig10_apf_trap_2d.toml"
    code, out, err = run_cli("plan", str(fig10), "--algorithm", "apf", "--json")
    s = json.loads(out)
    assert code == 1 and s["status"] == "stuck" and s["feasible"] is False and s["files"] == []
    assert len(s["stuck_at"]) == 3 and "stuck in a local minimum at (" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("cells", [None, "square", "hexagon"])
def test_plot_draws_the_world_and_the_path(small, tmp_path, cells):
    target = tmp_path / "plan.png"
    extra = ["--cells", cells] if cells else []
    code, out, err = run_cli("plan", str(small), "--json", "--plot", str(target), *extra)
    assert code == 0, err
    assert json.loads(out)["files"] == [str(target)]
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and target.stat().st_size > 10_000


@pytest.mark.parametrize("argv, fragment", [
    (["--plot", "x.jpg"], ".png"),
    (["--plot", "x.png", "--cells-level", "5"], "--cells-level"),
    (["--plot", "x.png", "--cells", "triangle"], "--cells"),
])
def test_bad_plot_options_exit_2(small, argv, fragment):
    code, out, err = run_cli("plan", str(small), *argv)
    assert code == 2 and out == "" and fragment in err and len(err.strip().splitlines()) == 1


def test_unwritable_targets_are_refused_before_planning(small, tmp_path):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    for argv in (["--out", str(a_file)], ["--out", str(a_file / "sub")], ["--plot", str(tmp_path)]):
        code, out, err = run_cli("plan", str(small), *argv)
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, (argv, err)
    assert a_file.read_text() == "x"


def test_out_writes_all_four_files_or_none(small, tmp_path):
    out_dir = tmp_path / "out"
    (out_dir / "small.geojson").mkdir(parents=True)  # the last of the set cannot be written
    code, _, err = run_cli("plan", str(small), "--out", str(out_dir))
    assert code == 1 and err == f"error: {out_dir / 'small.geojson'}: Is a directory\n"
    assert [p.name for p in out_dir.iterdir()] == ["small.geojson"]  # no .plan or .waypoints alone


@pytest.mark.parametrize("option", ["--population", "--waypoints", "--iterations"])
def test_absurd_sizes_are_bad_input_not_a_memory_error(small, option):
    code, _, err = run_cli("plan", str(small), option, "100000000000000")
    assert code == 2 and option in err and len(err.strip().splitlines()) == 1


def test_obstacle_names_cannot_break_the_one_line_error(tmp_path):
    bad = tmp_path / "nl.toml"
    bad.write_text(SMALL.replace('name = "ball"', 'name = "ball\\nerror: fake second line"'))
    code, _, err = run_cli("plan", str(bad))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "obstacles[0].name" in err


def test_a_needle_peak_far_outside_the_bounds_is_harmless(tmp_path):
    """Its slope bound underflows (inf * 0) instead of turning into NaN and crashing the checks."""
    bad = tmp_path / "nan.toml"
    bad.write_text(SMALL.replace("[planner]", "[[terrain.peaks]]\nheight_m = 10.0\ncenter = [70.0, 70.0]\n"
                                              "spread_m2 = 1e-308\n\n[planner]"))
    code, out, err = run_cli("plan", str(bad), "--json")
    assert code == 0, err
    assert json.loads(out)["validation"]["ok"] is True


def test_start_and_goal_a_few_metres_apart_far_from_home_are_accepted(tmp_path):
    far = tmp_path / "far.toml"
    text = SMALL.replace("start = [2.0, 2.0, 0.0]", "start = [1000002.0, 2.0, 5.0]")
    text = text.replace("goal = [28.0, 28.0, 20.0]", "goal = [1000007.0, 2.0, 5.0]")
    text = text.replace("min = [0.0, 0.0, 0.0]", "min = [1000000.0, 0.0, 0.0]")
    text = text.replace("max = [30.0, 30.0, 30.0]", "max = [1000030.0, 30.0, 30.0]")
    text = text.replace("center = [15.0, 15.0, 10.0]", "center = [1000015.0, 15.0, 10.0]")
    far.write_text(text)
    code, out, err = run_cli("plan", str(far), "--json", "--iterations", "5")
    assert code == 0, err


FIG08 = Path(__file__).parents[2] / "missions" / "fig08_circles_2d.toml"


def walled_fig08(top_m: float) -> str:
    """fig08 with a wall across x = 20 from below the bounds up to ``top_m``."""
    return FIG08.read_text() + (f'\n[[obstacles]]\ntype = "rectangle"\nname = "wall"\n'
                                f"min = [19.0, -3.0]\nmax = [21.0, {top_m}]\n")


@pytest.mark.parametrize("command", ["plan", "compare"])
def test_an_impossible_2d_world_is_bad_input_named_as_such(tmp_path, command):
    scenario = tmp_path / "walled2d.toml"
    scenario.write_text(walled_fig08(43.0))
    argv = [command, str(scenario)] + (["--out", str(tmp_path / "out")] if command == "plan" else [])
    code, _, err = run_cli(*argv, "--iterations", "5")
    assert code == 2 and err.count("\n") == 1
    assert err.startswith(f"error: {scenario}: impossible world: no collision-free path joins the start and the goal")
    assert not (tmp_path / "out").exists()
    # With a gap in the wall the same world is possible again: the verdict is the world's.
    gap = tmp_path / "gap.toml"
    gap.write_text(walled_fig08(30.0))
    code, _, err = run_cli(command, str(gap), "--iterations", "10")
    assert code != 2 and "impossible" not in err, err
