"""``show``, ``upload``, ``download`` and ``sim`` as a user runs them: real files, the real mock
vehicle on 127.0.0.1 UDP, one line and the right exit code for every refusal."""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

from uavpath_mission.cli.main import main
from uavpath_mission.geo.frames import Home
from uavpath_mission.mission import qgc_plan, wpl
from uavpath_mission.mission.convert import for_firmware
from uavpath_mission.mission.items import Firmware, MissionItem, MissionPlan

HOME = Home(-35.363261, 149.165230, 584.0)


@dataclass
class Run:
    code: int
    out: str
    err: str


def cli(*argv) -> Run:
    out, err = io.StringIO(), io.StringIO()
    code = main([str(a) for a in argv], stdout=out, stderr=err)
    return Run(code, out.getvalue(), err.getvalue())


def one_line(text: str) -> str:
    assert text.count("\n") == 1 and "Traceback" not in text, text
    return text.strip()


def _plan(firmware=Firmware.ARDUPILOT) -> MissionPlan:
    items = (MissionItem(0, 0, 16, x=-353632610, y=1491652300, z=584.0, current=1),
             MissionItem(1, 3, 22, param4=math.nan, x=-353632610, y=1491652300, z=10.0),
             MissionItem(2, 3, 16, param2=0.25, param4=math.nan, x=-353631892, y=1491655446, z=10.0),
             MissionItem(3, 3, 21, param4=math.nan, x=-353631892, y=1491655446, z=0.0))
    return MissionPlan(firmware, HOME, items)


@pytest.fixture
def huge_files(tmp_path) -> dict[str, Path]:
    d = json.loads(qgc_plan.dumps(_plan()))
    d["mission"]["items"][1]["params"][6] = 1e39
    plan = tmp_path / "althuge.plan"
    plan.write_text(json.dumps(d))
    wp = tmp_path / "alt_huge.waypoints"
    wp.write_text("QGC WPL 110\n"
                  "0\t1\t0\t16\t0.0\t0.0\t0.0\t0.0\t-35.36326100\t149.16523000\t584.0\t1\n"
                  "1\t0\t3\t22\t0.0\t0.0\t0.0\tnan\t-35.36326100\t149.16523000\t10.0\t1\n"
                  "2\t0\t3\t16\t1e39\t0.25\t0.0\tnan\t-35.36318920\t149.16554460\t10.0\t1\n")
    return {"plan": plan, "waypoints": wp}


@pytest.mark.parametrize("kind, where", [("plan", "mission item 2 (mission.items[1]): params[6] (z, the altitude)"),
                                         ("waypoints", "line 4: param1")])
@pytest.mark.parametrize("command", ["show", "upload"])
def test_values_beyond_the_wire_are_bad_input_for_show_and_upload(huge_files, kind, where, command):
    path = huge_files[kind]
    args = [command, path] + (["--connect", "sim"] if command == "upload" else [])
    r = cli(*args)
    line = one_line(r.err)
    assert r.code == 2 and r.out == "", r
    assert line.startswith(f"error: {path}: {where} 1e+39 does not fit MISSION_ITEM_INT's float32"), line


def test_a_second_listening_mock_on_a_taken_port_fails_naming_the_link():
    from uavpath_mission.link.connections import parse_connection
    from uavpath_mission.sim.ports import free_udp_port
    from uavpath_mission.sim.runner import MockRunner
    from uavpath_mission.sim.vehicle import MockVehicle

    port = free_udp_port()
    listen = f"udpin:127.0.0.1:{port}"
    first = MockRunner(lambda: MockVehicle(firmware=Firmware.ARDUPILOT, home=HOME), parse_connection(listen)).start()
    try:
        r = cli("sim", "--listen", listen, "--duration", "1")
        line = one_line(r.err)
        assert r.code == 1 and r.out == "", r
        assert line == f"error: cannot open connection {listen!r}: UDP port {port} on 127.0.0.1: another socket " \
                       "already listens there", line
        assert first.running  # the first vehicle is untouched
    finally:
        first.stop()
    # once the port is free again, the same command runs for its duration
    r = cli("sim", "--listen", listen, "--duration", "0.3")
    assert r.code == 0 and r.out.startswith(f"mock ArduPilot vehicle on {listen}"), r


# -- download -----------------------------------------------------------------------------------------------

@pytest.fixture
def with_fence_and_rally(tmp_path) -> Path:
    d = json.loads(qgc_plan.dumps(_plan()))
    d["geoFence"]["circles"] = [{"circle": {"center": [-35.3632, 149.1653], "radius": 50.0}, "inclusion": True,
                                 "version": 1}]
    d["rallyPoints"]["points"] = [[-35.3630, 149.1650, 30.0], [-35.3631, 149.1651, 25.0]]
    path = tmp_path / "all_three.plan"
    path.write_text(json.dumps(d))
    return path


@pytest.fixture
def mock_vehicle():
    from uavpath_mission.sim.runner import embedded

    runners = []

    def start(firmware=Firmware.ARDUPILOT, **kw):
        runner, conn = embedded(firmware, HOME, **kw)
        runners.append(runner)
        return runner, f"udpout:127.0.0.1:{conn.port}"
    yield start
    for r in runners:
        r.stop()


def test_download_into_waypoints_says_plainly_that_fence_and_rally_were_not_saved(tmp_path, with_fence_and_rally,
                                                                                 mock_vehicle):
    _, conn = mock_vehicle()
    assert cli("upload", with_fence_and_rally, "--connect", conn).code == 0
    target = tmp_path / "back.waypoints"
    r = cli("download", "--connect", conn, "-o", target)
    assert r.code == 0, r
    line = one_line(r.out)
    assert line == (f"downloaded 4 mission items, 1 fence items, 2 rally items from {conn}; saved the 4 mission "
                    f"items into {target}; 1 fence and 2 rally items were NOT saved: .waypoints cannot hold fence "
                    "or rally items (use -o FILE.plan to keep them)"), line
    assert len(target.read_text().splitlines()) == 1 + 4  # header, home row and the 3 items after it
    r = cli("download", "--connect", conn, "-o", tmp_path / "again.waypoints", "--json")
    summary = json.loads(r.out)
    assert summary["saved"] == {"mission": 4, "fence": 0, "rally": 0}
    assert summary["not_saved"] == {"fence": 1, "rally": 2}
    # a .plan keeps all three
    r = cli("download", "--connect", conn, "-o", tmp_path / "back.plan")
    assert r.code == 0 and "NOT saved" not in r.out
    back = qgc_plan.load(tmp_path / "back.plan")
    assert (len(back.mission), len(back.fence), len(back.rally)) == (4, 1, 2)


@pytest.mark.parametrize("name, words", [("x.txt", "the file must end in .plan or .waypoints"),
                                         ("x", "the file must end in .plan or .waypoints"),
                                         ("adir.plan", "is a directory"),
                                         ("afile/x.plan", "afile is not a directory")])
def test_a_download_target_we_cannot_write_is_refused_before_connecting(tmp_path, name, words):
    (tmp_path / "adir.plan").mkdir()
    (tmp_path / "afile").write_text("")
    dead = "udpout:127.0.0.1:9"  # nothing answers there: connecting first would take the 5 s heartbeat wait
    for conn in (dead, "sim"):
        r = cli("download", "--connect", conn, "-o", tmp_path / name)
        line = one_line(r.err)
        assert r.code == 2 and r.out == "", r
        assert line.startswith(f"error: -o {tmp_path / name}: ") and words in line, line
        assert "no hardware" not in r.err  # the embedded mock was never started


HOME_ROW = [HOME.lat_deg, HOME.lon_deg, HOME.alt_amsl_m]


@pytest.mark.parametrize("firmware", [Firmware.ARDUPILOT, Firmware.PX4])
def test_an_empty_vehicle_downloads_into_a_plan_with_its_home_and_not_into_waypoints(tmp_path, mock_vehicle,
                                                                                     firmware):
    # no mission, so no ArduPilot item 0: home comes from the vehicle's HOME_POSITION
    _, conn = mock_vehicle(firmware)
    target = tmp_path / "empty.plan"
    r = cli("download", "--connect", conn, "-o", target)
    assert r.code == 0 and one_line(r.out) == (f"downloaded 0 mission items, 0 fence items, 0 rally items from "
                                               f"{conn} into {target}"), r
    data = json.loads(target.read_text())
    assert data["mission"]["plannedHomePosition"] == pytest.approx(HOME_ROW, abs=1e-7)
    assert data["mission"]["items"] == [] and data["mission"]["firmwareType"] == firmware.mav_autopilot
    shown = json.loads(cli("show", target, "--json").out)
    assert [shown["home"][k] for k in ("lat_deg", "lon_deg", "alt_amsl_m")] == pytest.approx(HOME_ROW, abs=1e-7)
    # read back as an ArduPilot plan, the file's home becomes the home item 0; nothing else is there
    assert [it["seq"] for it in shown["mission"]] == ([0] if firmware is Firmware.ARDUPILOT else [])
    assert "home unknown" not in cli("show", target).out

    target = tmp_path / "empty.waypoints"
    r = cli("download", "--connect", conn, "-o", target)
    line = one_line(r.err)
    assert r.code == 1 and r.out == "" and not target.exists(), r
    assert line == (f"error: {conn}: the vehicle holds no mission items, so there is nothing to write after the "
                    f"home row: {target} not written (a .waypoints file starts with the home row; -o FILE.plan keeps "
                    "what was downloaded)"), line


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_a_px4_download_carries_the_vehicles_home_into_plan_and_waypoints(tmp_path, with_fence_and_rally,
                                                                          mock_vehicle, backend):
    if backend == "mavsdk":
        pytest.importorskip("mavsdk")  # its telemetry plugin reads the home
    download = ("download", "--backend", backend)
    _, conn = mock_vehicle(Firmware.PX4)
    assert cli("upload", with_fence_and_rally, "--connect", conn).code == 0
    target = tmp_path / "px4.plan"
    r = cli(*download, "--connect", conn, "-o", target)
    assert r.code == 0 and "plannedHomePosition is null" not in r.out, r
    assert json.loads(target.read_text())["mission"]["plannedHomePosition"] == pytest.approx(HOME_ROW, abs=1e-7)
    back = qgc_plan.load(target)
    assert back.home_known and len(back.mission) == 3 and back.home.lat_deg == pytest.approx(HOME.lat_deg, abs=1e-7)
    # with a home it goes to ArduPilot too (home item added), and back to PX4 as it is
    _, ardupilot = mock_vehicle(Firmware.ARDUPILOT)
    assert cli("upload", target, "--connect", ardupilot).code == 0
    assert cli("upload", target, "--connect", conn).code == 0
    wp = tmp_path / "px4.waypoints"
    r = cli(*download, "--connect", conn, "-o", wp)
    assert r.code == 0 and "saved the 3 mission items" in one_line(r.out), r
    rows = [line.split("\t") for line in wp.read_text().splitlines()[1:]]
    assert len(rows) == 1 + 3 and rows[0][:4] == ["0", "1", "0", "16"]  # the home row, then the mission
    assert [float(v) for v in rows[0][8:11]] == pytest.approx(HOME_ROW, abs=1e-7)
    assert [r[3] for r in rows[1:]] == ["22", "16", "21"]


@pytest.mark.parametrize("given", [None, "ardupilot"])
def test_mavsdk_upload_makes_the_file_fit_for_the_vehicles_firmware_unless_told(tmp_path, mock_vehicle, given):
    """``upload FILE --backend mavsdk``: an ArduPilot file reaches a PX4 vehicle without its home
    item (PX4 would fly it as a waypoint), as on the pymavlink path; --firmware is the operator's word."""
    pytest.importorskip("mavsdk")
    path = tmp_path / "ap.plan"
    path.write_text(qgc_plan.dumps(_plan()))
    runner, conn = mock_vehicle(Firmware.PX4)
    r = cli("upload", path, "--connect", conn, "--backend", "mavsdk", "--json", *(["--firmware", given] if given else []))
    assert r.code == 0, r
    summary = json.loads(r.out)
    firmware = Firmware(given or "px4")
    sent = for_firmware(_plan(), firmware).mission
    stored = runner.vehicle.server.lists["mission"]
    assert summary["firmware"] == firmware.value and summary["verified"] == {"mission": len(sent)}
    assert [(it.seq, it.command, it.frame, it.x, it.y) for it in stored] == [
        (it.seq, it.command, it.frame, it.x, it.y) for it in sent]
    assert len(stored) == len(_plan().mission) - (0 if given else 1)



@pytest.mark.parametrize("suffix", [".plan", ".waypoints"])
@pytest.mark.parametrize("firmware", [Firmware.ARDUPILOT, Firmware.PX4])
def test_a_mavsdk_download_learns_the_firmware_and_writes_what_pymavlink_writes(tmp_path, mock_vehicle, firmware,
                                                                                suffix):
    """No --firmware: through MAVSDK too the heartbeat decides, so ArduPilot's item 0 is read as its
    home, not kept as a waypoint at the home; the file is the pymavlink download's, byte for byte."""
    pytest.importorskip("mavsdk")
    path = tmp_path / "ap.plan"
    path.write_text(qgc_plan.dumps(_plan()))
    _, conn = mock_vehicle(firmware)
    assert cli("upload", path, "--connect", conn).code == 0
    files = {}
    for backend in ("pymavlink", "mavsdk"):
        files[backend] = tmp_path / f"{backend}{suffix}"
        r = cli("download", "--connect", conn, "--backend", backend, "-o", files[backend], "--json")
        assert r.code == 0 and json.loads(r.out)["firmware"] == firmware.value, r
    assert files["mavsdk"].read_text() == files["pymavlink"].read_text()
    back = qgc_plan.load(files["mavsdk"]) if suffix == ".plan" else wpl.load(files["mavsdk"], firmware)
    assert back.firmware is firmware and back.home_known
    assert (back.home.lat_deg, back.home.lon_deg, back.home.alt_amsl_m) == pytest.approx(
        (HOME.lat_deg, HOME.lon_deg, HOME.alt_amsl_m), abs=1e-7)
    flown = [it for it in back.mission if back.firmware is not Firmware.ARDUPILOT or it.seq != 0]
    assert [(it.command, it.x, it.y, it.z) for it in flown] == [(it.command, it.x, it.y, it.z) for it in _plan().mission[1:]]


def test_a_mavsdk_download_of_a_generic_vehicle_needs_its_firmware_given(tmp_path, generic_vehicle):
    """MAVSDK's own autopilot server says GENERIC: refused (exit 1, one line, no file) without
    --firmware; with it, the firmware given decides what item 0 is."""
    conn, _ = generic_vehicle
    path = tmp_path / "ap.plan"
    path.write_text(qgc_plan.dumps(_plan()))
    assert cli("upload", path, "--connect", conn, "--backend", "mavsdk", "--firmware", "ardupilot").code == 0
    target = tmp_path / "back.plan"
    r = cli("download", "--connect", conn, "--backend", "mavsdk", "-o", target)
    assert r.code == 1 and r.out == "" and not target.exists(), r
    assert one_line(r.err) == (f"error: {conn}: the vehicle's heartbeat names neither ArduPilot nor PX4 (MAVSDK reads "
                               "it as GENERIC), so its firmware is not known and nothing was downloaded; say which it "
                               "runs with --firmware ardupilot|px4")
    r = cli("download", "--connect", conn, "--backend", "mavsdk", "--firmware", "ardupilot", "-o", target, "--json")
    assert r.code == 0 and json.loads(r.out)["firmware"] == "ardupilot", r
    back = qgc_plan.load(target)
    assert back.home_known and (back.home.lat_deg, back.home.lon_deg) == pytest.approx((HOME.lat_deg, HOME.lon_deg))
    assert [(it.command, it.x, it.y) for it in back.mission[1:]] == [(it.command, it.x, it.y) for it in _plan().mission[1:]]


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_clear_reports_the_firmware_it_checked_for(tmp_path, mock_vehicle, backend):
    """ArduPilot keeps its home item after a clear; the check excuses it because the heartbeat said
    ArduPilot, and the report says so."""
    if backend == "mavsdk":
        pytest.importorskip("mavsdk")
    path = tmp_path / "ap.plan"
    path.write_text(qgc_plan.dumps(_plan()))
    runner, conn = mock_vehicle(Firmware.ARDUPILOT)
    assert cli("upload", path, "--connect", conn).code == 0
    r = cli("clear", "--connect", conn, "--backend", backend, "--json")
    assert r.code == 0 and json.loads(r.out) == {"connection": conn, "cleared": True, "firmware": "ardupilot"}, r
    assert len(runner.vehicle.server.lists["mission"]) <= 1  # at most the home item


def test_a_mavsdk_clear_of_a_generic_vehicle_claims_no_firmware(tmp_path, generic_vehicle):
    """Clearing needs no firmware: a GENERIC vehicle is cleared and checked with no item excused, and
    the report claims no firmware for it; --firmware is the operator's word."""
    conn, _ = generic_vehicle
    path = tmp_path / "ap.plan"
    path.write_text(qgc_plan.dumps(_plan()))
    assert cli("upload", path, "--connect", conn, "--backend", "mavsdk", "--firmware", "px4").code == 0
    r = cli("clear", "--connect", conn, "--backend", "mavsdk", "--json")
    assert r.code == 0 and json.loads(r.out) == {"connection": conn, "cleared": True, "firmware": None}, r
    r = cli("clear", "--connect", conn, "--backend", "mavsdk", "--firmware", "ardupilot", "--json")
    assert r.code == 0 and json.loads(r.out)["firmware"] == "ardupilot", r


@pytest.fixture
def home_less_vehicle():
    """A scripted PX4-like vehicle (tests/fake_vehicle.py) that holds a mission and never answers
    MAV_CMD_REQUEST_MESSAGE, as an old firmware might not; ``home_result`` makes it answer."""
    from fake_vehicle import AUTOPILOT_PX4, FakeVehicle, make_items, run_vehicle_over_udp

    from uavpath_mission.sim.ports import free_udp_port

    started = []

    def start(home_result=None):
        port = free_udp_port()
        fake = FakeVehicle(atomic=True, stored={0: make_items(3)}, home_result=home_result)
        started.append(run_vehicle_over_udp(f"udpin:127.0.0.1:{port}", fake, autopilot=AUTOPILOT_PX4))
        return fake, f"udpout:127.0.0.1:{port}"
    yield start
    for v in started:
        v.stop()


@pytest.mark.parametrize("home_result", [None, 3], ids=["silent", "unsupported"])
def test_a_vehicle_that_does_not_send_its_home_downloads_with_home_unknown(tmp_path, home_less_vehicle, mock_vehicle,
                                                                          home_result):
    import time

    fake, conn = home_less_vehicle(home_result)
    fast = ("--timeout", "0.2", "--retries", "1")
    target = tmp_path / "old.plan"
    began = time.monotonic()
    r = cli("download", "--connect", conn, "-o", target, *fast)
    assert r.code == 0 and "plannedHomePosition is null" in one_line(r.out), r
    assert time.monotonic() - began < 4.0  # the home request is bounded by --timeout and --retries
    assert fake.home_requests == (2 if home_result is None else 1)  # asked, resent once if silent, never more
    assert json.loads(target.read_text())["mission"]["plannedHomePosition"] == [None, None, None]
    back = qgc_plan.load(target)
    assert not back.home_known and len(back.mission) == 3
    # without a home ArduPilot would need a home item: refused, not invented
    _, ardupilot = mock_vehicle(Firmware.ARDUPILOT)
    r = cli("upload", target, "--connect", ardupilot)
    assert r.code == 2 and "no home position (plannedHomePosition is null)" in one_line(r.err), r
    wp = tmp_path / "old.waypoints"
    r = cli("download", "--connect", conn, "-o", wp, *fast)
    assert r.code == 1 and r.out == "" and not wp.exists(), r
    assert one_line(r.err) == (f"error: {conn}: px4 keeps home out of its mission, and the vehicle did not send its "
                               f"HOME_POSITION, so no home was read: {wp} not written (a .waypoints file starts with "
                               "the home row; -o FILE.plan keeps what was downloaded)")


@pytest.mark.parametrize("autopilot, stored", [("px4", 3), ("ardupilot", 0), ("ardupilot", 3)])
def test_the_home_is_asked_for_beside_the_list_downloads_not_after_them(tmp_path, autopilot, stored):
    """PX4 is asked before its mission is read and an empty ArduPilot before its fence, so the wait
    for a home that never comes overlaps the transfers; an ArduPilot mission's item 0 is its home,
    so that vehicle is not asked at all."""
    from fake_vehicle import AUTOPILOT_ARDUPILOT, AUTOPILOT_PX4, FakeVehicle, make_items, run_vehicle_over_udp

    from uavpath_mission.link.messages import CommandLong, MissionRequestList
    from uavpath_mission.sim.ports import free_udp_port

    port = free_udp_port()
    fake = FakeVehicle(atomic=autopilot == "px4", stored={0: make_items(stored)})
    v = run_vehicle_over_udp(f"udpin:127.0.0.1:{port}", fake,
                             autopilot=AUTOPILOT_PX4 if autopilot == "px4" else AUTOPILOT_ARDUPILOT)
    try:
        r = cli("download", "--connect", f"udpout:127.0.0.1:{port}", "-o", tmp_path / "x.plan")
    finally:
        v.stop()
    assert r.code == 0, r
    asked = [i for i, m in enumerate(fake.heard) if isinstance(m, CommandLong) and m.command == 512]
    lists_before = {m.mission_type for m in fake.heard[:asked[0] if asked else None]
                    if isinstance(m, MissionRequestList)}
    if (autopilot, stored) == ("ardupilot", 3):
        assert not asked and lists_before == {0, 1, 2}
    else:
        assert lists_before == ({0} if autopilot == "ardupilot" else set()), fake.heard


@pytest.mark.parametrize("firmware", [Firmware.ARDUPILOT, Firmware.PX4])
def test_a_file_with_nothing_to_upload_is_refused_not_verified(tmp_path, mock_vehicle, firmware):
    _, conn = mock_vehicle(firmware)
    assert cli("upload", write_plan(tmp_path / "full.plan", _plan(firmware)), "--connect", conn).code == 0
    full = _plan(firmware)
    nothing = replace(full, mission=full.mission[:1] if firmware is Firmware.ARDUPILOT else ())  # home alone
    empty = write_plan(tmp_path / "empty.plan", nothing)
    r = cli("upload", empty, "--connect", conn)
    assert r.code == 2 and r.out == ""
    assert one_line(r.err) == (f"error: {empty}: no mission, fence or rally items to upload (the vehicle would keep "
                               "what it holds; `clear` empties it)")


def write_plan(path: Path, plan: MissionPlan) -> Path:
    path.write_text(qgc_plan.dumps(plan))
    return path


def test_a_refused_upload_says_how_many_items_the_vehicle_may_now_hold(tmp_path, mock_vehicle):
    from uavpath_mission.sim.faults import load_profile

    _, conn = mock_vehicle(Firmware.ARDUPILOT, profile=load_profile("flaky-nack"))  # refuses item 3
    r = cli("upload", write_plan(tmp_path / "m.plan", _plan()), "--connect", conn)
    assert r.code == 1 and "refused the upload at mission item 3 of 4" in one_line(r.err), r
    assert "may now hold the first 3 of 4 new items" in r.err  # items 0-2: item 3 was refused, not stored
    r = cli("download", "--connect", conn, "-o", tmp_path / "back.plan", "--json")
    assert r.code == 0 and json.loads(r.out)["items"]["mission"] == 3, r
