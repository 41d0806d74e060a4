"""``plan --end rtl --upload CONN`` to a vehicle whose heartbeat names the other firmware: the link
converts the items for it, and that vehicle climbs to its own default return altitude, so the
return is checked again there before anything is sent. The real mock on 127.0.0.1 UDP."""

from __future__ import annotations

import io
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from uavpath_mission.cli.main import main
from uavpath_mission.mission import qgc_plan
from uavpath_mission.mission.convert import for_firmware
from uavpath_mission.mission.items import Cmd, Firmware
from uavpath_mission.safety.validator import PathLimits, validate_path
from uavpath_mission.scenario.load import load_scenario

FIG11 = Path(__file__).parents[2] / "missions" / "fig11_spheres_3d.toml"  # its ArduPilot RTL is clear
# The firmwares' documented defaults (ArduPilot RTL_ALT 1500 cm, PX4 RTL_RETURN_ALT 60 m), written
# out here rather than read from the code under test.
DEFAULT_RTL_ALT_M = {Firmware.ARDUPILOT: 15.0, Firmware.PX4: 60.0}


def cli(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = main([str(a) for a in argv], stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def one_line(text: str) -> str:
    assert text.count("\n") == 1 and "Traceback" not in text, text
    return text.strip()


def way_home(scenario_path: Path, rtl_alt_m: float) -> str | None:
    """The validator's first word on an RTL from the goal at ``rtl_alt_m`` (None: clear), by the
    documented rule spelled out again: up to the return altitude above the pad unless higher, level
    over the pad, down."""
    s = load_scenario(scenario_path)
    v = s.vehicle
    up = max(s.goal[2], s.start[2] + rtl_alt_m)
    home = np.array([s.goal, (*s.goal[:2], up), (*s.start[:2], up), s.start], float)
    report = validate_path(home, s.world, PathLimits(v.safety_margin_m, v.min_agl_m, v.max_agl_m, math.inf))
    return None if report.ok else report.first()


@pytest.fixture
def vehicle():
    """Start a mock of a firmware at a scenario's home (its start pad) on a free UDP port."""
    from uavpath_mission.sim.runner import embedded

    runners = []

    def start(firmware: Firmware, scenario_path: Path = FIG11, **kw):
        runner, conn = embedded(firmware, load_scenario(scenario_path).home, **kw)
        runners.append(runner)
        return runner, f"udpout:127.0.0.1:{conn.port}"
    yield start
    for r in runners:
        r.stop()


GENERIC_REFUSED = {
    "mavsdk": ("the vehicle's heartbeat names neither ArduPilot nor PX4 (MAVSDK reads it as GENERIC), so its "
               "firmware is not known and nothing was uploaded; say which it runs with --firmware ardupilot|px4"),
    "pymavlink": ("the vehicle's heartbeat names autopilot 0, neither ArduPilot (3) nor PX4 (12); say which with "
                  "--firmware"),
}


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_a_heartbeat_naming_neither_firmware_takes_an_explicit_firmware_never_the_default(generic_vehicle, backend):
    """A GENERIC autopilot is no firmware: plan's default --firmware is not the operator's word on
    the vehicle (refused, exit 1, nothing sent), on either backend; an explicit one is."""
    conn, received = generic_vehicle
    code, out, err = cli("plan", FIG11, "--upload", conn, "--backend", backend)
    assert code == 1 and one_line(err) == f"error: {conn}: {GENERIC_REFUSED[backend]}", (code, err)
    assert received == []
    code, out, err = cli("plan", FIG11, "--upload", conn, "--backend", backend, "--firmware", "ardupilot", "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["upload"]["firmware"] == "ardupilot" and received == [summary["mission"]["items"]]


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_upload_file_to_a_generic_vehicle_takes_the_files_flavour(generic_vehicle, backend, tmp_path):
    # A file written for a firmware says which it is for; `upload` has no default to mistake for that.
    conn, received = generic_vehicle
    code, _, err = cli("plan", FIG11, "--firmware", "px4", "--out", tmp_path)
    assert code == 0, err
    code, out, err = cli("upload", tmp_path / "fig11_spheres_3d.plan", "--connect", conn, "--backend", backend, "--json")
    assert code == 0, err
    summary = json.loads(out)
    stored = len(qgc_plan.load(tmp_path / "fig11_spheres_3d.plan").mission)
    assert summary["firmware"] == "px4" and received == [stored]


def holds(conn: str, tmp_path: Path) -> int:
    """How many mission items the vehicle holds, downloaded back over the link."""
    code, out, err = cli("download", "--connect", conn, "-o", tmp_path / "back.plan", "--json")
    assert code == 0, err
    return json.loads(out)["items"]["mission"]


def tall(tmp_path: Path, op_range_m: float | None = None) -> Path:
    """fig11 with a ceiling above PX4's default return altitude (and optionally a shorter range)."""
    s = load_scenario(FIG11)
    ceiling = s.start[2] + DEFAULT_RTL_ALT_M[Firmware.PX4] + 2 * s.vehicle.safety_margin_m + 5.0
    text, raised = re.subn(r"(\[bounds\]\nmin = \[[^]]*\]\nmax = \[[^,]*,[^,]*, )[^]]*\]", rf"\g<1>{ceiling:.1f}]",
                           FIG11.read_text())
    assert raised == 1
    if op_range_m is not None:
        text = text.replace("op_range_m = 3500.0", f"op_range_m = {op_range_m:.1f}")
    path = tmp_path / "fig11_tall.toml"
    path.write_text(text)
    return path


def test_controls_fig11_returns_clear_at_ardupilots_default_and_not_at_px4s(tmp_path):
    assert way_home(FIG11, DEFAULT_RTL_ALT_M[Firmware.ARDUPILOT]) is None
    assert "outside the bounds" in way_home(FIG11, DEFAULT_RTL_ALT_M[Firmware.PX4])
    assert way_home(tall(tmp_path), DEFAULT_RTL_ALT_M[Firmware.PX4]) is None


@pytest.mark.parametrize("fly, backend", [(False, "pymavlink"), (True, "pymavlink"), (False, "mavsdk")],
                         ids=["pymavlink", "pymavlink-fly", "mavsdk"])
def test_an_rtl_checked_at_ardupilots_default_is_not_uploaded_to_a_px4_vehicle(tmp_path, vehicle, fly, backend):
    if backend == "mavsdk":
        pytest.importorskip("mavsdk")
    runner, conn = vehicle(Firmware.PX4)
    code, out, err = cli("plan", FIG11, "--end", "rtl", "--upload", conn, "--backend", backend,
                         *(["--fly"] if fly else []))
    line = one_line(err)
    assert code == 2 and out == "", (code, out, err)
    # names the link, the vehicle's firmware, its parameter and value, why, and what to do
    assert line.startswith(f"error: {conn}: the vehicle is PX4 (its heartbeat)"), line
    assert "RTL_ALT = 15 m" in line and "PX4's default RTL_RETURN_ALT = 60 m its route is not valid" in line, line
    where = re.sub(r"^.*point \d+ ", "", way_home(FIG11, DEFAULT_RTL_ALT_M[Firmware.PX4]))  # the corner, the rule
    assert where in line, (where, line)
    assert "nothing was uploaded" in line and "--firmware px4" in line and "--rtl-alt" in line, line
    assert runner.items_taken == 0 and not runner.vehicle.armed
    assert holds(conn, tmp_path) == 0


def test_a_range_that_px4s_climb_does_not_fit_is_refused_too(tmp_path, vehicle):
    """The ceiling clears 60 m but the climb there and back down costs range the export never counted."""
    need = {}
    for fw in Firmware:
        code, out, err = cli("plan", tall(tmp_path), "--end", "rtl", "--json", "--firmware", fw.value)
        assert code == 0, err
        need[fw] = json.loads(out)["mission"]["required_m"]
    assert need[Firmware.ARDUPILOT] < need[Firmware.PX4]
    scenario = tall(tmp_path, op_range_m=(need[Firmware.ARDUPILOT] + need[Firmware.PX4]) / 2)
    runner, conn = vehicle(Firmware.PX4, scenario)
    code, out, err = cli("plan", scenario, "--end", "rtl", "--upload", conn)
    line = one_line(err)
    assert code == 2 and out == "", (code, out, err)
    assert f"RTL_RETURN_ALT = 60 m the mission needs {need[Firmware.PX4]:.0f} m of range" in line, line
    assert "nothing was uploaded" in line and "--firmware px4" in line, line
    assert runner.items_taken == 0 and holds(conn, tmp_path) == 0


@pytest.mark.parametrize("given", ["option", "scenario"])
def test_a_given_return_altitude_is_the_vehicles_on_either_firmware_and_uploads(tmp_path, vehicle, given):
    scenario, extra = FIG11, ["--rtl-alt", "15"]
    if given == "scenario":
        scenario, extra = tmp_path / "fig11_rtl15.toml", []
        scenario.write_text(FIG11.read_text().replace("[vehicle]\n", "[vehicle]\nrtl_alt_m = 15\n", 1))
    _, conn = vehicle(Firmware.PX4)
    code, out, err = cli("plan", scenario, "--end", "rtl", "--upload", conn, "--json", *extra)
    assert code == 0, err
    summary = json.loads(out)
    up = summary["upload"]
    assert up["firmware"] == "px4" and "rechecked" not in up, up
    # ArduPilot's home item is not a PX4 item: one fewer, ending with the RTL
    assert up["verified"]["mission"] == summary["mission"]["items"] - 1 == holds(conn, tmp_path)
    back = json.loads((tmp_path / "back.plan").read_text())["mission"]["items"]
    assert back[-1]["command"] == Cmd.NAV_RETURN_TO_LAUNCH


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
@pytest.mark.parametrize("firmware, end", [(Firmware.ARDUPILOT, "rtl"), (Firmware.PX4, "land")])
def test_a_matching_firmware_or_no_rtl_is_uploaded_as_before(tmp_path, vehicle, firmware, end, backend):
    """The export is ArduPilot's (the default --firmware): the vehicle stores it as it is, or, for
    PX4, converted (no home item, which PX4 would fly as a waypoint), on either backend."""
    if backend == "mavsdk":
        pytest.importorskip("mavsdk")
    runner, conn = vehicle(firmware)
    code, out, err = cli("plan", FIG11, "--end", end, "--upload", conn, "--backend", backend, "--out", tmp_path,
                         "--json")
    assert code == 0, err
    up = json.loads(out)["upload"]
    assert up["firmware"] == firmware.value and "rechecked" not in up, up
    sent = for_firmware(qgc_plan.load(tmp_path / "fig11_spheres_3d.plan"), firmware).mission
    stored = runner.vehicle.server.lists["mission"]
    assert [(it.seq, it.command, it.frame, it.x, it.y) for it in stored] == [
        (it.seq, it.command, it.frame, it.x, it.y) for it in sent]
    assert [it.z for it in stored] == pytest.approx([it.z for it in sent], abs=1e-3)
    assert (stored[0].command == Cmd.NAV_TAKEOFF) is (firmware is Firmware.PX4)  # ArduPilot's item 0 is home
    assert up["verified"]["mission"] == len(sent) == holds(conn, tmp_path) > 0


def test_a_px4_vehicle_whose_own_return_is_clear_gets_it_checked_then_flies_it(tmp_path, vehicle):
    scenario = tall(tmp_path)
    _, conn = vehicle(Firmware.PX4, scenario, speed=20.0)
    code, out, err = cli("plan", scenario, "--end", "rtl", "--upload", conn, "--fly", "--json")
    assert code == 0, err
    summary = json.loads(out)
    px4 = DEFAULT_RTL_ALT_M[Firmware.PX4]
    assert summary["mission"]["rtl_alt_m"] == DEFAULT_RTL_ALT_M[Firmware.ARDUPILOT]  # what the files were checked at
    r = summary["upload"]["rechecked"]
    assert r["rtl_alt_m"] == px4 and r["length_m"] > summary["mission"]["length_m"], r
    fly = summary["fly"]
    # the track is filled in along the PX4 return, which the vehicle flew: within the margin of it
    assert fly["landed"] and fly["validation"]["ok"] and fly["max_offset_m"] < 0.05, fly
    assert fly["length_m"] == pytest.approx(r["length_m"], abs=1.0), (fly, r)
