"""``plan --out`` writes missions that independent parsers read back to our items; ``show`` checks files."""

import io
import json
import math
from pathlib import Path

import pytest
from interop import FIXTURES
from pymavlink import mavwp

from uavpath_mission.cli.main import main
from uavpath_mission.mission import qgc_plan, wpl
from uavpath_mission.mission.items import Cmd, Firmware

MISSIONS = sorted((Path(__file__).parents[2] / "missions").glob("*.toml"))
COMBOS = [("ardupilot", "relative", "land"), ("ardupilot", "amsl", "rtl"), ("ardupilot", "terrain", "loiter"),
          ("px4", "relative", "rtl"), ("px4", "amsl", "land")]
# An RTL flies straight home from the goal at its altitude: through the circles (columns) of the
# 2-D worlds and past a sphere of fig12 (0.62 m, inside the 1 m margin). Only fig11's way home is clear.
RTL_BLOCKED = {"fig08_circles_2d", "fig09_apf_2d", "fig10_apf_trap_2d", "fig12_terrain_3d"}


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    rc = main([str(a) for a in argv], stdout=out, stderr=err)
    return rc, out.getvalue(), err.getvalue()


def same(a: float, b: float, tol: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= tol


@pytest.mark.parametrize("firmware, frame, end", COMBOS)
@pytest.mark.parametrize("scenario", MISSIONS, ids=lambda p: p.stem)
def test_every_scenario_exports_files_that_independent_parsers_read_back(tmp_path, mission_raw, scenario,
                                                                         firmware, frame, end):
    rc, out, err = run("plan", scenario, "--seed", 1, "--iterations", 40, "--out", tmp_path, "--json",
                       "--firmware", firmware, "--frame", frame, "--end", end)
    if end == "rtl" and scenario.stem in RTL_BLOCKED:
        assert rc == 2 and out == "" and list(tmp_path.iterdir()) == []
        assert err.count("\n") == 1 and "route (with --end rtl) is not valid" in err and "obstacles[" in err
        return
    assert rc == 0, err
    summary = json.loads(out)
    name = scenario.stem
    files = {Path(f).name for f in summary["files"]}
    assert {f"{name}.plan", f"{name}.waypoints", f"{name}.geojson", f"{name}.path.json"} <= files
    plan = qgc_plan.load(tmp_path / f"{name}.plan")
    assert plan.firmware is Firmware(firmware) and len(plan.mission) == summary["mission"]["items"]
    # The .waypoints file holds the same mission.
    again = wpl.load(tmp_path / f"{name}.waypoints", Firmware(firmware))
    assert len(again.mission) == len(plan.mission)  # PX4: the file's home row is not an item
    for a, b in zip(again.mission, plan.mission):
        assert (a.command, a.frame, a.x, a.y) == (b.command, b.frame, b.x, b.y)
    # MAVSDK's parser (a GENERIC autopilot: no home item) gives exactly our items.
    theirs = mission_raw.import_qgroundcontrol_mission(str(tmp_path / f"{name}.plan")).mission_items
    ours = plan.mission[1:] if firmware == "ardupilot" else plan.mission
    assert len(theirs) == len(ours)
    for t, o in zip(theirs, ours):
        assert (t.command, t.frame, t.x, t.y, t.mission_type) == (o.command, o.frame, o.x, o.y, o.mission_type)
        for x, y in zip((t.param1, t.param2, t.param3, t.param4, t.z), (*o.params, o.z)):
            assert same(x, y, max(1e-4, 2.4e-7 * abs(y)))  # MAVSDK keeps params and z as float32
    # pymavlink loads the .waypoints: row 0 home, then every item at the same place.
    loader = mavwp.MAVWPLoader()
    shift = 1 if firmware == "px4" else 0  # row 0 is home in the file either way
    assert loader.load(str(tmp_path / f"{name}.waypoints")) == len(again.mission) + shift
    for i, item in enumerate(again.mission):
        wp = loader.wp(i + shift)
        assert (wp.command, wp.frame) == (item.command, item.frame)
        if item.has_position:
            assert abs(wp.x - item.lat_deg) < 1e-7 and abs(wp.y - item.lon_deg) < 1e-7
    commands = [it.command for it in plan.mission]
    assert Cmd.NAV_TAKEOFF in commands and Cmd.DO_CHANGE_SPEED in commands
    assert commands[-1] == {"land": Cmd.NAV_LAND, "rtl": Cmd.NAV_RETURN_TO_LAUNCH, "loiter": Cmd.NAV_LOITER_UNLIM}[end]


def test_px4_with_terrain_frame_is_bad_input(tmp_path):
    rc, _, err = run("plan", MISSIONS[-1], "--iterations", 5, "--out", tmp_path, "--firmware", "px4", "--frame", "terrain")
    assert rc == 2 and "PX4" in err and err.count("\n") == 1
    assert not any(tmp_path.iterdir())


def test_a_mission_over_the_range_is_refused_with_the_numbers(tmp_path):
    text = MISSIONS[0].read_text().replace("op_range_m = 3500.0", "op_range_m = 80.0")
    assert "op_range_m = 80.0" in text
    scenario = tmp_path / "short_range.toml"
    scenario.write_text(text)
    out_dir = tmp_path / "out"
    rc, _, err = run("plan", scenario, "--seed", 1, "--iterations", 40, "--out", out_dir)
    assert rc == 1 and err.count("\n") == 1 and "Traceback" not in err
    assert "needs" in err and "80 m" in err and "reserve" in err, err
    assert not out_dir.exists() or not any(out_dir.iterdir())


def test_fence_is_refused_when_the_path_flies_over_an_aerial_obstacle(tmp_path):
    rc, _, err = run("plan", MISSIONS[3], "--seed", 1, "--iterations", 40, "--out", tmp_path, "--fence")
    assert rc == 1 and "--fence" in err and "sphere" in err
    assert not any(tmp_path.iterdir())


def test_fence_goes_into_the_plan_when_the_ground_track_is_clear(tmp_path, mission_raw):
    rc, out, err = run("plan", MISSIONS[0], "--seed", 1, "--iterations", 40, "--out", tmp_path, "--fence", "--json")
    assert rc == 0, err
    plan = qgc_plan.load(tmp_path / f"{MISSIONS[0].stem}.plan")
    assert len(plan.fence_circles) == 7 and len(plan.fence_polygons) == 1 and plan.fence_polygons[0].inclusion
    theirs = mission_raw.import_qgroundcontrol_mission(str(tmp_path / f"{MISSIONS[0].stem}.plan")).geofence_items
    assert [(t.command, t.x, t.y) for t in theirs] == [(o.command, o.x, o.y) for o in plan.fence]


def test_show_prints_our_files_and_real_ones(tmp_path):
    assert run("plan", MISSIONS[1], "--seed", 1, "--iterations", 20, "--out", tmp_path)[0] == 0
    for suffix in (".plan", ".waypoints"):
        rc, out, err = run("show", tmp_path / f"{MISSIONS[1].stem}{suffix}")
        assert rc == 0, err
        assert "NAV_TAKEOFF" in out and "NAV_LAND" in out
    rc, out, _ = run("show", FIXTURES / "qgc" / "MissionPlanner.waypoints", "--json")
    assert rc == 0 and len(json.loads(out)["mission"]) == 6


@pytest.mark.parametrize("path", [FIXTURES / "qgc" / "ArduPilotSITL-ArduCopter.plan",
                                  FIXTURES / "mavsdk" / "qgroundcontrol_sample_wrong_mission_version.plan"])
def test_show_rejects_what_a_vehicle_or_parser_would_reject(path):
    rc, out, err = run("show", path)
    assert rc == 2 and out == "" and err.count("\n") == 1 and str(path) in err and "Traceback" not in err


def test_show_rejects_unknown_files(tmp_path):
    odd = tmp_path / "mission.kml"
    odd.write_text("<kml/>")
    rc, _, err = run("show", odd)
    assert rc == 2 and "expected .plan or .waypoints" in err


@pytest.mark.parametrize("altitude", ["0.0", "-10.0"])
def test_a_2d_world_flown_on_or_under_the_ground_is_bad_input(tmp_path, altitude):
    text = MISSIONS[0].read_text().replace("altitude_m = 10.0", f"altitude_m = {altitude}")
    assert f"altitude_m = {altitude}" in text
    scenario = tmp_path / "ground.toml"
    scenario.write_text(text)
    rc, out, err = run("plan", scenario, "--iterations", 5, "--out", tmp_path / "a", "--takeoff-alt", "15")
    assert rc == 2 and out == "" and err.count("\n") == 1 and f"{scenario}: altitude_m" in err
    assert not (tmp_path / "a").exists()


def test_the_takeoff_altitude_is_flown_and_checked_against_the_world(tmp_path):
    rc, _, err = run("plan", MISSIONS[0], "--seed", 1, "--iterations", 20, "--out", tmp_path / "a",
                     "--takeoff-alt", "15")
    assert rc == 0, err
    plan = qgc_plan.load(tmp_path / "a" / f"{MISSIONS[0].stem}.plan")
    takeoff = next(it for it in plan.mission if it.command == Cmd.NAV_TAKEOFF)
    assert takeoff.z == 15.0
    # fig12's ceiling is 45 m: a climb to 200 m leaves the world, whatever the planned path.
    fig12 = next(m for m in MISSIONS if m.stem == "fig12_terrain_3d")
    rc, out, err = run("plan", fig12, "--seed", 1, "--iterations", 5, "--out", tmp_path / "b", "--takeoff-alt", "200")
    assert rc == 2 and out == "" and err.count("\n") == 1
    assert "route (with --takeoff-alt 200) is not valid" in err and "outside the bounds" in err, err
    assert not (tmp_path / "b").exists()


@pytest.mark.parametrize("option, value", [("--reserve", "1.5"), ("--reserve", "x"), ("--takeoff-alt", "-3"),
                                           ("--takeoff-alt", "nan")])
def test_bad_export_options_are_bad_input(tmp_path, option, value):
    rc, _, err = run("plan", MISSIONS[0], "--iterations", 5, "--out", tmp_path, option, value)
    assert rc == 2 and option in err and err.count("\n") == 1


def test_a_leg_limit_that_makes_too_many_items_for_mavlink_names_the_key_and_writes_nothing(tmp_path):
    text = (Path(__file__).parents[2] / "missions" / "fig08_circles_2d.toml").read_text()
    assert "max_leg_m" not in text
    scenario = tmp_path / "tiny_legs.toml"
    scenario.write_text(text.replace("[vehicle]\n", "[vehicle]\nmax_leg_m = 0.0009\n", 1))
    out_dir = tmp_path / "out"
    rc, out, err = run("plan", scenario, "--iterations", 40, "--out", out_dir, "--plot", tmp_path / "p.png")
    assert rc == 2 and out == "", (rc, err)
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"error: {scenario}: vehicle.max_leg_m: splits the planned path into a mission of "), err
    assert "uint16" in err and "(got 0.0009)" in err, err
    assert not out_dir.exists() and not (tmp_path / "p.png").exists()
