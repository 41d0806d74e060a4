"""The MAVSDK backend against a real MAVSDK vehicle (an AUTOPILOT Mavsdk with MissionRawServer) on 127.0.0.1."""

import math
import threading
import time
from dataclasses import astuple, fields, replace

import numpy as np
import pytest

from uavpath_mission.errors import InputError, LinkError
from uavpath_mission.geo.frames import Home
from uavpath_mission.link.connections import parse_connection
from uavpath_mission.link.mavsdk_link import (
    MAVSDK_HOME_WAIT_S,
    clear_mavsdk,
    download_plan_mavsdk,
    from_mavsdk,
    to_mavsdk,
    upload_plan_mavsdk,
)
from uavpath_mission.mission.build import MissionPolicy, build_mission
from uavpath_mission.mission.convert import for_firmware
from uavpath_mission.mission.fence import fence_items
from uavpath_mission.mission.items import (
    Cmd,
    FenceCircle,
    FencePolygon,
    Firmware,
    Frame,
    MissionItem,
    MissionType,
    deg_to_e7,
)
from uavpath_mission.sim.ports import free_udp_port

pytest.importorskip("mavsdk")  # the optional extra; our module imports it lazily

HOME = Home(-35.363261, 149.165230, 584.0)
PATH = np.array([[0, 0, 0], [0, 0, 20], [60, 0, 20], [60, 40, 25], [0, 40, 0]], float)
TIMEOUT_S = 5.0


class Vehicle:
    """MAVSDK acting as the autopilot; records every list its MissionRawServer receives."""

    def __init__(self):
        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.mission_raw_server import MissionRawServer

        self.port = free_udp_port()
        self.received: list[tuple[str, tuple[MissionItem, ...]]] = []
        self._lock = threading.Lock()
        self.ap = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
        self.ap.add_any_connection(f"udpin://127.0.0.1:{self.port}")
        self.server = MissionRawServer(self.ap.server_component(0))
        self.server.subscribe_incoming_mission(self._incoming)

    def _incoming(self, result, plan, _user_data):
        with self._lock:
            self.received.append((result.name, tuple(from_mavsdk(i) for i in plan.mission_items)))

    def wait_received(self, n: int, timeout_s: float = 3.0):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            with self._lock:
                if len(self.received) >= n:
                    return list(self.received)
            time.sleep(0.02)
        with self._lock:
            return list(self.received)


@pytest.fixture(scope="module")
def vehicle():
    v = Vehicle()
    try:
        yield v
    finally:
        v.ap.destroy()


def f32(item: MissionItem) -> MissionItem:
    """What a vehicle stores: params and z as float32, x/y as the same integers."""
    floats = {f.name: float(np.float32(getattr(item, f.name))) for f in fields(item)
              if isinstance(getattr(item, f.name), float)}
    return replace(item, **floats)


def key(item: MissionItem):
    """Every field, NaN comparable to NaN."""
    return tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in astuple(item))


def keys(items):
    return [key(f32(it)) for it in items]


def sample_plan(firmware: Firmware):
    plan = build_mission(PATH, HOME, MissionPolicy(firmware=firmware, cruise_speed_mps=7.5))
    circles = (FenceCircle(-35.3630, 149.1655, 12.5, inclusion=False),)
    polygons = (FencePolygon(((-35.3640, 149.1645), (-35.3640, 149.1665), (-35.3620, 149.1660)), inclusion=True),)
    rally = (MissionItem(0, Frame.GLOBAL_RELATIVE_ALT, Cmd.NAV_RALLY_POINT, x=deg_to_e7(-35.3628),
                         y=deg_to_e7(149.1650), z=15.0, mission_type=MissionType.RALLY),)
    return replace(plan, fence=fence_items(circles, polygons), rally=rally, fence_circles=circles,
                   fence_polygons=polygons)


def test_items_convert_exactly_both_ways():
    item = MissionItem(7, Frame.GLOBAL_RELATIVE_ALT, Cmd.NAV_WAYPOINT, 0.5, float("nan"), -1.0, float("nan"),
                       x=-899999999, y=1799999999, z=float("nan"), current=1, autocontinue=0,
                       mission_type=MissionType.FENCE)
    raw = to_mavsdk(item)
    assert (raw.x, raw.y, type(raw.x), type(raw.y)) == (-899999999, 1799999999, int, int)
    assert key(from_mavsdk(raw)) == key(item)
    assert key(from_mavsdk(raw.to_c_struct())) == key(f32(item))  # through the C struct MAVSDK sends


@pytest.mark.parametrize("built, firmware", [(Firmware.ARDUPILOT, Firmware.ARDUPILOT), (Firmware.PX4, Firmware.PX4),
                                             (Firmware.PX4, Firmware.ARDUPILOT)], ids=["ap", "px4", "px4-as-ap"])
def test_upload_verify_download_clear(vehicle, built, firmware):
    conn = parse_connection(f"udpout:127.0.0.1:{vehicle.port}")
    plan = sample_plan(built)
    sent = for_firmware(plan, firmware)
    if firmware is Firmware.ARDUPILOT:
        assert sent.mission[0].command == Cmd.NAV_WAYPOINT and sent.mission[0].frame == Frame.GLOBAL  # home item
    before = len(vehicle.received)

    report = upload_plan_mavsdk(conn, plan, firmware=firmware, timeout_s=TIMEOUT_S, name="test")
    assert report.firmware is firmware  # given: the operator's word, over MAVSDK's GENERIC heartbeat
    assert report.counts == {"mission": len(sent.mission), "fence": len(sent.fence), "rally": 1}

    got = vehicle.wait_received(before + 3)[before:]
    assert [r for r, _ in got] == ["SUCCESS"] * 3
    assert [keys(items) for _, items in got] == [keys(sent.mission), keys(sent.fence), keys(sent.rally)]

    # MAVSDK's server sends no HOME_POSITION (test_a_home_never_sent_stays_unknown): no need to wait for one
    got_firmware, back, home = download_plan_mavsdk(conn, firmware=firmware, timeout_s=TIMEOUT_S, home_wait_s=0.1,
                                                    name="test")
    assert got_firmware is firmware  # given: the operator's word, over MAVSDK's GENERIC heartbeat
    assert {n: keys(items) for n, items in back.items()} == {
        "mission": keys(sent.mission), "fence": keys(sent.fence), "rally": keys(sent.rally)}
    assert math.isnan(back["mission"][1 if firmware is Firmware.ARDUPILOT else 0].param4)  # take-off yaw unset
    assert home is None

    assert clear_mavsdk(conn, firmware=firmware, timeout_s=TIMEOUT_S, name="test") is firmware
    assert download_plan_mavsdk(conn, firmware=firmware, timeout_s=TIMEOUT_S, home_wait_s=0.1, name="test") == (
        firmware, {"mission": (), "fence": (), "rally": ()}, None)


def test_a_home_never_sent_stays_unknown_and_is_waited_for_a_bounded_time(vehicle):
    """MAVSDK's autopilot server answers no home request: the download still succeeds, with no home
    (never a made-up one), after at most the bounded wait beside the transfers."""
    conn = parse_connection(f"udpout:127.0.0.1:{vehicle.port}")
    started = time.monotonic()
    _, lists, home = download_plan_mavsdk(conn, firmware=Firmware.PX4, timeout_s=TIMEOUT_S, name="test")
    assert home is None and set(lists) == {"mission", "fence", "rally"}
    assert time.monotonic() - started < 2.5 + MAVSDK_HOME_WAIT_S  # the first heartbeat (1 Hz), then the wait



def test_a_generic_vehicle_is_downloaded_only_with_a_firmware_given(vehicle):
    """MAVSDK's own autopilot server says GENERIC: which firmware it runs decides whether mission item
    0 is a home, so without --firmware nothing is read (one line naming the link and what to do)."""
    conn = parse_connection(f"udpout:127.0.0.1:{vehicle.port}")
    with pytest.raises(LinkError) as err:
        download_plan_mavsdk(conn, timeout_s=TIMEOUT_S, home_wait_s=0.1, name="test")
    assert str(err.value) == ("test: the vehicle's heartbeat names neither ArduPilot nor PX4 (MAVSDK reads it as "
                              "GENERIC), so its firmware is not known and nothing was downloaded; say which it runs "
                              "with --firmware ardupilot|px4")
    learned, lists, _ = download_plan_mavsdk(conn, firmware=Firmware.ARDUPILOT, timeout_s=TIMEOUT_S, home_wait_s=0.1,
                                             name="test")
    assert learned is Firmware.ARDUPILOT and set(lists) == {"mission", "fence", "rally"}


def test_a_generic_vehicle_is_cleared_claiming_no_firmware(vehicle):
    """Clearing needs no firmware (only ArduPilot's home item is excused when checking): a GENERIC
    vehicle is cleared and checked with nothing excused, and no firmware is claimed for it."""
    conn = parse_connection(f"udpout:127.0.0.1:{vehicle.port}")
    assert upload_plan_mavsdk(conn, replace(sample_plan(Firmware.PX4), fence=(), rally=()), firmware=Firmware.PX4,
                              timeout_s=TIMEOUT_S, name="test").counts["mission"] > 0
    assert clear_mavsdk(conn, timeout_s=TIMEOUT_S, name="test") is None
    assert download_plan_mavsdk(conn, firmware=Firmware.PX4, timeout_s=TIMEOUT_S, home_wait_s=0.1, name="test")[1] == {
        "mission": (), "fence": (), "rally": ()}


@pytest.fixture
def mock():
    from uavpath_mission.sim.runner import embedded

    runners = []

    def start(firmware):
        runner, conn = embedded(firmware, HOME)
        runners.append(runner)
        return runner, parse_connection(f"udpout:127.0.0.1:{conn.port}")
    yield start
    for r in runners:
        r.stop()


@pytest.mark.parametrize("firmware, with_mission", [(Firmware.PX4, True), (Firmware.PX4, False),
                                                    (Firmware.ARDUPILOT, False), (Firmware.ARDUPILOT, True)],
                         ids=["px4", "px4-empty", "ardupilot-empty", "ardupilot"])
def test_download_reads_the_vehicles_home_through_telemetry(mock, firmware, with_mission):
    """No firmware given: the mock's heartbeat names it. PX4 keeps home out of its mission and an empty
    ArduPilot has no item 0: the home is the mock's HOME_POSITION, exactly. An ArduPilot mission's
    item 0 is its home, so there it is not read."""
    runner, conn = mock(firmware)
    if with_mission:
        plan = replace(sample_plan(firmware), fence=(), rally=())
        assert upload_plan_mavsdk(conn, plan, firmware=firmware, timeout_s=TIMEOUT_S, name="test").counts["mission"] > 0
    learned, lists, home = download_plan_mavsdk(conn, timeout_s=TIMEOUT_S, name="test")
    assert learned is firmware and bool(lists["mission"]) == with_mission
    if firmware is Firmware.ARDUPILOT and with_mission:
        assert home is None and (lists["mission"][0].lat_deg, lists["mission"][0].lon_deg) == pytest.approx(
            (HOME.lat_deg, HOME.lon_deg), abs=1e-7)
        return
    expected = runner.vehicle.home_position()
    assert home is not None and (home.lat_e7, home.lon_e7, home.alt_mm) == (
        expected.lat_e7, expected.lon_e7, expected.alt_mm)
    assert (home.lat_deg, home.lon_deg, home.alt_amsl_m) == pytest.approx((HOME.lat_deg, HOME.lon_deg, HOME.alt_amsl_m))


@pytest.mark.parametrize("built, firmware", [(Firmware.ARDUPILOT, Firmware.PX4), (Firmware.PX4, Firmware.ARDUPILOT),
                                             (Firmware.ARDUPILOT, Firmware.ARDUPILOT), (Firmware.PX4, Firmware.PX4)],
                         ids=["ap-to-px4", "px4-to-ap", "ap", "px4"])
def test_upload_learns_the_vehicles_firmware_and_converts_for_it(mock, built, firmware):
    """No firmware given: the mock's heartbeat decides, and the vehicle stores the plan converted for
    it (an ArduPilot plan's home item is no PX4 item: PX4 would fly it as a waypoint); a matching one
    goes as it is. The check sees exactly what is then sent."""
    runner, conn = mock(firmware)
    plan = sample_plan(built)
    seen = []
    report = upload_plan_mavsdk(conn, plan, timeout_s=TIMEOUT_S, name="test", check=seen.append)
    sent = for_firmware(plan, firmware)
    assert report.firmware is firmware and [p.firmware for p in seen] == [firmware]
    assert {n: keys(getattr(seen[0], n)) for n in ("mission", "fence", "rally")} == {
        n: keys(getattr(sent, n)) for n in ("mission", "fence", "rally")}
    stored = runner.vehicle.server.lists
    assert {n: keys(stored[n]) for n in ("mission", "fence", "rally")} == {
        "mission": keys(sent.mission), "fence": keys(sent.fence), "rally": keys(sent.rally)}
    home_first = stored["mission"][0].frame == Frame.GLOBAL and stored["mission"][0].command == Cmd.NAV_WAYPOINT
    assert home_first is (firmware is Firmware.ARDUPILOT)
    assert len(stored["mission"]) == len(plan.mission) + {(Firmware.ARDUPILOT, Firmware.PX4): -1,
                                                          (Firmware.PX4, Firmware.ARDUPILOT): 1}.get((built, firmware), 0)
    assert report.counts == {"mission": len(sent.mission), "fence": len(sent.fence), "rally": 1}


def test_a_check_that_refuses_leaves_the_vehicle_untouched(mock):
    runner, conn = mock(Firmware.PX4)

    def refuse(plan):
        raise InputError(f"refused a {plan.firmware.value} plan")
    with pytest.raises(InputError, match="^refused a px4 plan$"):
        upload_plan_mavsdk(conn, sample_plan(Firmware.ARDUPILOT), timeout_s=TIMEOUT_S, name="test", check=refuse)
    assert runner.items_taken == 0 and all(not items for items in runner.vehicle.server.lists.values())


def test_a_heartbeat_naming_neither_firmware_is_refused_unless_one_is_given(vehicle):
    """MAVSDK's own autopilot server says GENERIC: with no firmware and no fallback nothing is sent,
    at once; a fallback (plan's explicit --firmware) is used then."""
    conn = parse_connection(f"udpout:127.0.0.1:{vehicle.port}")
    plan = replace(sample_plan(Firmware.PX4), fence=(), rally=())
    before = len(vehicle.received)
    started = time.monotonic()
    with pytest.raises(LinkError) as err:
        upload_plan_mavsdk(conn, plan, timeout_s=TIMEOUT_S, name="test")
    assert str(err.value) == ("test: the vehicle's heartbeat names neither ArduPilot nor PX4 (MAVSDK reads it as "
                              "GENERIC), so its firmware is not known and nothing was uploaded; say which it runs "
                              "with --firmware ardupilot|px4")
    assert time.monotonic() - started < 2.5  # the first heartbeat (1 Hz), no wait after it
    assert len(vehicle.wait_received(before + 1, timeout_s=0.5)) == before
    report = upload_plan_mavsdk(conn, plan, fallback=Firmware.ARDUPILOT, timeout_s=TIMEOUT_S, name="test")
    assert report.firmware is Firmware.ARDUPILOT and report.counts == {"mission": len(plan.mission) + 1}
    assert [keys(items) for _, items in vehicle.wait_received(before + 1)[before:]] == [
        keys(for_firmware(plan, Firmware.ARDUPILOT).mission)]


def test_listening_side_works_too():
    """Our side listens (udpin) and the vehicle sends to it: the other way round."""
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw_server import MissionRawServer

    port = free_udp_port()
    ap = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    try:
        ap.add_any_connection(f"udpout://127.0.0.1:{port}")
        server = MissionRawServer(ap.server_component(0))  # kept: a dropped plugin is destroyed
        conn = parse_connection(f"udpin:127.0.0.1:{port}")
        plan = replace(sample_plan(Firmware.PX4), fence=(), rally=())
        assert upload_plan_mavsdk(conn, plan, firmware=Firmware.PX4, timeout_s=TIMEOUT_S).counts == {
            "mission": len(plan.mission)}
        assert server is not None
    finally:
        ap.destroy()


@pytest.mark.parametrize("operation", ["upload", "download", "clear"])
def test_dead_link_raises_within_the_timeout(operation):
    conn = parse_connection(f"udpout:127.0.0.1:{free_udp_port()}")
    calls = {
        "upload": lambda: upload_plan_mavsdk(conn, sample_plan(Firmware.PX4), firmware=Firmware.PX4,
                                             timeout_s=1.0, name="dead"),
        "download": lambda: download_plan_mavsdk(conn, firmware=Firmware.PX4, timeout_s=1.0, name="dead"),
        "clear": lambda: clear_mavsdk(conn, timeout_s=1.0, name="dead"),
    }
    started = time.monotonic()
    with pytest.raises(LinkError, match=r"^dead: no vehicle on udpout://127\.0\.0\.1:\d+") as err:
        calls[operation]()
    assert time.monotonic() - started < 3.0
    assert "\n" not in str(err.value)
