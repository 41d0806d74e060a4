"""``plan --out`` writes missions that independent parsers read back to our items; ``show`` checks files."""

import io
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from interop import FIXTURES
from pymavlink import mavwp

from uavpath_mission.cli.main import main
from uavpath_mission.mission import qgc_plan, wpl
from uavpath_mission.mission.items import Cmd, Firmware
from uavpath_mission.safety.validator import PathLimits, validate_path
from uavpath_mission.scenario.load import load_scenario

MISSIONS = sorted((Path(__file__).parents[2] / "missions").glob("*.toml"))
# (firmware, frame, ending, --rtl-alt): the firmwares' default return altitudes, and one given.
COMBOS = [("ardupilot", "relative", "land", None), ("ardupilot", "amsl", "rtl", None),
          ("ardupilot", "terrain", "loiter", None), ("px4", "relative", "rtl", None), ("px4", "amsl", "land", None),
          ("px4", "amsl", "rtl", 12.0)]
# The firmwares' documented defaults (ArduPilot RTL_ALT 1500 cm, PX4 RTL_RETURN_ALT 60 m), written
# out here rather than read from the code under test.
DEFAULT_RTL_ALT_M = {"ardupilot": 15.0, "px4": 60.0}


def rtl_refusal(path: Path, firmware: str, rtl_alt_m: float | None) -> str | None:
    """What the export must say of an RTL from ``path``'s goal (None: nothing, it is clear), by the
    documented rule spelled out again here: straight up to the return altitude above the start pad
    unless already higher, level over the pad, down; the independent validator judges that way home.
    A 2-D world is flown at its one altitude: a return above it is refused before any geometry."""
    s = load_scenario(path)
    alt = DEFAULT_RTL_ALT_M[firmware] if rtl_alt_m is None else rtl_alt_m
    w, v = s.world, s.vehicle
    if w.dimensions == 2:
        if alt > w.altitude_m:
            return "altitude_m"
        home = np.array([s.goal, s.start], float)
    else:
        up = max(s.goal[2], s.start[2] + alt)
        home = np.array([s.goal, (*s.goal[:2], up), (*s.start[:2], up), s.start], float)
    report = validate_path(home, w, PathLimits(v.safety_margin_m, v.min_agl_m, v.max_agl_m, math.inf))
    if report.ok:
        return None
    return "lies outside the bounds" if report.violations[0].rule == "bounds" else \
        re.search(r"obstacles\[\d+\]", report.first()).group(0)


def test_the_rtl_rule_blocks_what_it_should_on_the_shipped_scenarios():
    """Controls for rtl_refusal: straight home from the goal crosses the 2-D circles and passes 0.62 m
    from fig12's sphere (inside its 1 m margin); PX4's 60 m leaves the 3-D worlds' ceilings."""
    by_name = {m.stem: m for m in MISSIONS}
    assert rtl_refusal(by_name["fig11_spheres_3d"], "ardupilot", None) is None
    assert rtl_refusal(by_name["fig12_terrain_3d"], "ardupilot", None) == "obstacles[1]"
    assert rtl_refusal(by_name["fig12_terrain_3d"], "px4", None) == "lies outside the bounds"
    assert rtl_refusal(by_name["fig08_circles_2d"], "ardupilot", None) == "altitude_m"  # flown at 10 m
    assert rtl_refusal(by_name["fig09_apf_2d"], "ardupilot", None).startswith("obstacles[")  # at its 15 m


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    rc = main([str(a) for a in argv], stdout=out, stderr=err)
    return rc, out.getvalue(), err.getvalue()


def same(a: float, b: float, tol: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= tol


@pytest.mark.parametrize("firmware, frame, end, rtl_alt_m", COMBOS)
@pytest.mark.parametrize("scenario", MISSIONS, ids=lambda p: p.stem)
def test_every_scenario_exports_files_that_independent_parsers_read_back(tmp_path, mission_raw, scenario,
                                                                         firmware, frame, end, rtl_alt_m):
    given = [] if rtl_alt_m is None else ["--rtl-alt", rtl_alt_m]
    rc, out, err = run("plan", scenario, "--seed", 1, "--iterations", 40, "--out", tmp_path, "--json",
                       "--firmware", firmware, "--frame", frame, "--end", end, *given)
    refusal = rtl_refusal(scenario, firmware, rtl_alt_m) if end == "rtl" else None
    if refusal is not None:
        assert rc == 2 and out == "" and list(tmp_path.iterdir()) == []
        assert err.count("\n") == 1 and "route (with --end rtl and " in err and refusal in err, err
        said = f"--rtl-alt {rtl_alt_m:g}" if rtl_alt_m is not None else f"= {DEFAULT_RTL_ALT_M[firmware]:g} m"
        assert said in err and "--rtl-alt" in err, err  # names the option to change, and the value used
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
    if end == "rtl":
        assert summary["mission"]["rtl_alt_m"] == (DEFAULT_RTL_ALT_M[firmware] if rtl_alt_m is None else rtl_alt_m)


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
                                           ("--takeoff-alt", "nan"), ("--rtl-alt", "-1"), ("--rtl-alt", "nan"),
                                           ("--rtl-alt", "10001"), ("--rtl-alt", "high")])
def test_bad_export_options_are_bad_input(tmp_path, option, value):
    rc, _, err = run("plan", MISSIONS[0], "--iterations", 5, "--out", tmp_path, option, value, "--end", "rtl")
    assert rc == 2 and option in err and err.count("\n") == 1


def test_rtl_alt_without_an_rtl_ending_is_refused(tmp_path):
    rc, out, err = run("plan", MISSIONS[0], "--iterations", 5, "--out", tmp_path, "--rtl-alt", "20")
    assert rc == 2 and out == "" and not any(tmp_path.iterdir())
    assert err == "error: --rtl-alt 20 sets where an RTL ending returns: it needs --end rtl\n"


def fig12() -> Path:
    return next(m for m in MISSIONS if m.stem == "fig12_terrain_3d")


@pytest.mark.parametrize("how", ["option", "key", "px4-default"])
def test_a_return_altitude_above_the_ceiling_is_refused_naming_where_it_came_from(tmp_path, how):
    """fig12 is clear at 40 m on the way home; an RTL that climbs above its ceiling first leaves
    the world, whether the altitude is given, the scenario's, or PX4's default (60 m)."""
    ceiling = load_scenario(fig12()).world.bounds_hi[2]
    over = ceiling + 5.0
    scenario, extra = fig12(), []
    if how == "option":
        extra = ["--rtl-alt", f"{over:g}"]
    elif how == "key":
        scenario = tmp_path / "fig12_own_rtl.toml"
        text = fig12().read_text()
        assert "[vehicle]\n" in text and "rtl_alt_m" not in text
        scenario.write_text(text.replace("[vehicle]\n", f"[vehicle]\nrtl_alt_m = {over:g}\n", 1))
    else:
        extra = ["--firmware", "px4"]
        assert DEFAULT_RTL_ALT_M["px4"] > ceiling
    out_dir = tmp_path / "out"
    rc, out, err = run("plan", scenario, "--seed", 1, "--iterations", 20, "--out", out_dir, "--end", "rtl", *extra)
    assert rc == 2 and out == "" and not out_dir.exists(), err
    assert err.count("\n") == 1 and "Traceback" not in err and err.startswith(f"error: {scenario}: "), err
    named = {"option": f"--rtl-alt {over:g}", "key": f"vehicle.rtl_alt_m = {over:g}",
             "px4-default": "PX4's default return altitude RTL_RETURN_ALT = 60 m"}[how]
    assert f"(with --end rtl and {named}" in err and "lies outside the bounds" in err, err
    height = over if how != "px4-default" else DEFAULT_RTL_ALT_M["px4"]
    assert f", {height:.2f})" in err, err  # the point of the climb that leaves the world


def test_a_given_return_altitude_under_the_ceiling_clears_fig12_and_its_climb_is_in_the_range(tmp_path):
    """ArduPilot's default 15 m keeps fig12's return at the goal's 30 m, past a sphere; 40 m (the
    vehicle's own RTL_ALT, given) clears it, and the range counts the climb from 30 to 40 m."""
    s = load_scenario(fig12())
    assert rtl_refusal(fig12(), "ardupilot", None) is not None and rtl_refusal(fig12(), "ardupilot", 40.0) is None
    rc, out, err = run("plan", fig12(), "--seed", 1, "--iterations", 20, "--out", tmp_path / "a", "--json",
                       "--end", "rtl", "--rtl-alt", "40")
    assert rc == 0, err
    rtl = json.loads(out)["mission"]
    rc, out, err = run("plan", fig12(), "--seed", 1, "--iterations", 20, "--json")  # the same path, landing
    assert rc == 0, err
    land = json.loads(out)["mission"]
    assert rtl["rtl_alt_m"] == 40.0 and land["rtl_alt_m"] is None
    # land: up to the goal's altitude and down to the goal's ground; rtl: up on to 40, down from 40 at the pad
    goal_ground = float(s.world.terrain.height_at(s.goal[0], s.goal[1]))
    assert rtl["climb_m"] == pytest.approx(land["climb_m"] + (40.0 - s.goal[2]), abs=1e-6)
    assert rtl["descent_m"] == pytest.approx(land["descent_m"] - (s.goal[2] - goal_ground) + 40.0, abs=1e-6)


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
