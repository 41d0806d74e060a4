"""MockVehicle against our GCS machines over an in-memory link, in fake time."""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np
import pytest

from uavpath_mission.geo.frames import Home, LocalFrame
from uavpath_mission.link.client import DownloadClient, HomeClient, SetCurrentClient, UploadClient
from uavpath_mission.link.machine import Timing
from uavpath_mission.link.messages import (
    Address,
    CommandAck,
    CommandLong,
    GlobalPositionInt,
    Heartbeat,
    HomePosition,
    MissionCurrent,
    MissionItemReached,
    MissionRequest,
    MissionRequestInt,
    MissionRequestList,
    MissionResult,
)
from uavpath_mission.mission.build import MissionPolicy, build_mission
from uavpath_mission.mission.energy import mission_budget
from uavpath_mission.mission.items import Cmd, Firmware, MissionItem, deg_to_e7
from uavpath_mission.sim.vehicle import HOME_PERIOD_S, MockVehicle

AP, PX4 = Firmware.ARDUPILOT, Firmware.PX4
HOME = Home(-35.363261, 149.165230, 584.0)
GCS = Address(255, 190, 1, 1)
AUTO = {AP: 3, PX4: (4 << 16) | (4 << 24)}
INITIAL = {AP: 0, PX4: 1 << 16}  # STABILIZE, MANUAL
ARM, SET_MODE, MISSION_START = 400, 176, 300
LAND_PATH = np.array([[0, 0, 0], [0, 0, 20], [150, 0, 20], [150, 120, 35], [40, 160, 25], [40, 160, 0]], float)
AIR_PATH = np.array([[0, 0, 0], [0, 0, 20], [150, 0, 20], [150, 120, 35], [40, 160, 35]], float)
RATES = {"cruise_speed_mps": 10.0, "climb_rate_mps": 3.0, "descent_rate_mps": 1.5}


class Sim:
    """One vehicle and one ground station; every message arrives 10 ms after it was sent."""

    def __init__(self, vehicle: MockVehicle, now: float = 100.0):
        self.v, self.now = vehicle, now
        self.queue: list = []
        self.n = itertools.count()
        self.heard: list[tuple[float, object]] = []  # (time sent, message) of all the vehicle said
        self.machine = None
        self.send(vehicle.start(now), "gcs")

    def send(self, messages, to: str) -> None:
        for m in messages:
            if to == "gcs":
                self.heard.append((self.now, m))
            heapq.heappush(self.queue, (self.now + 0.01, next(self.n), to, m))

    def run(self, t_max: float, until=lambda: False) -> None:
        while not until():
            times = [self.v.deadline_s] + ([self.queue[0][0]] if self.queue else [])
            if self.machine is not None and self.machine.deadline_s is not None:
                times.append(self.machine.deadline_s)
            if min(times) > t_max:
                self.now = t_max
                return
            self.now = max(self.now, min(times))
            while self.queue and self.queue[0][0] <= self.now:
                _, _, to, m = heapq.heappop(self.queue)
                if to == "vehicle":
                    self.send(self.v.receive(m, self.now), "gcs")
                elif self.machine is not None and not self.machine.done:
                    self.send(self.machine.receive(m, self.now), "vehicle")
            if self.v.deadline_s <= self.now:
                self.send(self.v.poll(self.now), "gcs")
            if self.machine is not None and self.machine.deadline_s is not None and self.machine.deadline_s <= self.now:
                self.send(self.machine.poll(self.now), "vehicle")

    def operate(self, machine, t_max: float = 120.0):
        self.machine = machine
        self.send(machine.start(self.now), "vehicle")
        self.run(self.now + t_max, lambda: machine.done)
        return machine.outcome

    def command(self, command: int, *params: float, target=GCS) -> CommandAck | None:
        p = (tuple(float(x) for x in params) + (0.0,) * 7)[:7]
        mark = len(self.heard)
        self.send([CommandLong(target, command, p)], "vehicle")
        self.run(self.now + 1.0, lambda: any(isinstance(m, CommandAck) for _, m in self.heard[mark:]))
        acks = [m for _, m in self.heard[mark:] if isinstance(m, CommandAck)]
        return acks[0] if acks else None

    def fly(self, t_max: float = 600.0) -> None:
        """Until the vehicle is disarmed again (or t_max s)."""
        self.run(self.now + t_max, lambda: not self.v.armed)

    def said(self, kind, since: float = -math.inf):
        return [(t, m) for t, m in self.heard if isinstance(m, kind) and t >= since]


def plan(firmware=AP, end="land", path=LAND_PATH, ground_m=None, **kw):
    return build_mission(path, HOME, MissionPolicy(firmware=firmware, end=end, **kw), ground_m)


def vehicle(firmware=AP, **kw) -> MockVehicle:
    return MockVehicle(firmware=firmware, home=HOME, **{**RATES, **kw})


def uploaded(firmware=AP, end="land", path=LAND_PATH, rtl_alt_m=None, **kw):
    p = plan(firmware, end, path, **kw)
    sim = Sim(vehicle(firmware, rtl_alt_m=rtl_alt_m))
    out = sim.operate(UploadClient(p.mission))
    assert out.ok, out.message
    return sim, p


def enu_of(item: MissionItem) -> np.ndarray:
    return LocalFrame(HOME).to_enu(item.lat_deg, item.lon_deg, HOME.alt_amsl_m)[0]


# -- the mission protocol ---------------------------------------------------------------------------

@pytest.mark.parametrize("firmware", [AP, PX4])
@pytest.mark.parametrize("end", ["land", "rtl"])
def test_upload_then_download_gives_the_mission_back(firmware, end):
    sim, p = uploaded(firmware, end)
    down = sim.operate(DownloadClient())
    assert down.ok, down.message
    assert len(down.items) == len(p.mission) and all(a.same_as(b) for a, b in zip(down.items, p.mission))
    kind = MissionRequest if firmware is AP else MissionRequestInt  # the firmware's request by default
    requests = [m for _, m in sim.heard if isinstance(m, (MissionRequest, MissionRequestInt))]
    assert requests and all(type(m) is kind for m in requests)
    assert sim.v.server.storage == ("itemwise" if firmware is AP else "atomic")


@pytest.mark.parametrize("mission_type", [1, 2])
def test_fence_and_rally_are_stored_apart_and_not_flown(mission_type):
    command = {1: Cmd.NAV_FENCE_CIRCLE_INCLUSION, 2: Cmd.NAV_RALLY_POINT}[mission_type]
    items = [MissionItem(seq=0, frame=3, command=command, param1=500.0, x=deg_to_e7(HOME.lat_deg + 1e-3),
                         y=deg_to_e7(HOME.lon_deg), z=30.0, mission_type=mission_type)]
    sim = Sim(vehicle(PX4))
    assert sim.operate(UploadClient(items, mission_type=mission_type)).ok
    assert sim.operate(DownloadClient(mission_type=mission_type)).items[0].same_as(items[0])
    assert sim.v.server.lists["mission"] == ()
    assert sim.command(MISSION_START).result == 2 and not sim.v.armed  # nothing to fly


def test_capacity_request_kind_storage_and_refusals_reach_the_server():
    p = plan(PX4)
    sim = Sim(vehicle(PX4, capacity=3))
    out = sim.operate(UploadClient(p.mission))
    assert not out.ok and out.result == MissionResult.NO_SPACE
    sim = Sim(vehicle(PX4, request_kind="legacy", storage="itemwise", refuse={2: MissionResult.DENIED}))
    out = sim.operate(UploadClient(p.mission))
    assert not out.ok and out.result == MissionResult.DENIED and "item 2" in out.message
    assert any(isinstance(m, MissionRequest) for _, m in sim.heard)
    assert len(sim.v.server.lists["mission"]) == 2  # item by item: the two before the refusal


@pytest.mark.parametrize("firmware", [AP, PX4])
def test_request_message_242_sends_the_home_position_and_other_ids_are_unsupported(firmware):
    sim = Sim(vehicle(firmware))
    out = sim.operate(HomeClient())
    assert out.ok and out.home == HomePosition(Address(1, 1), -353632610, 1491652300, 584_000)
    assert sim.command(512, 242).result == 0  # ACCEPTED, after the HOME_POSITION
    assert sim.command(512, 33).result == 3  # GLOBAL_POSITION_INT on request: UNSUPPORTED by the mock
    assert sim.command(512, math.nan).result == 3
    # the mission is untouched, and an empty ArduPilot vehicle still says where home is
    assert sim.v.server.lists["mission"] == () and not sim.v.armed


@pytest.mark.parametrize("firmware", [AP, PX4])
def test_px4_streams_its_home_position_unasked_and_ardupilot_does_not(firmware):
    """PX4 sends HOME_POSITION when its home is set and then at 0.5 Hz, so a ground station gets it
    without asking; ArduPilot only when asked. A reboot sets the home again: sent at once."""
    sim = Sim(vehicle(firmware))
    t0 = sim.now
    sim.run(t0 + 9.0)
    homes = sim.said(HomePosition)
    if firmware is AP:
        assert homes == []
        return
    period = HOME_PERIOD_S[PX4]
    assert [t - t0 for t, _ in homes] == pytest.approx([k * period for k in range(int(9.0 / period) + 1)])
    assert all(m == sim.v.home_position() and m.addr.target_system == 0 for _, m in homes)  # broadcast
    sim.v.reboot(sim.now)
    rebooted = sim.now
    sim.run(rebooted + 0.5)
    assert [t for t, _ in sim.said(HomePosition, since=rebooted)] == pytest.approx([rebooted])
    out = sim.operate(HomeClient())  # a request may be answered by the stream or the reply: the same home
    assert out.ok and out.home == sim.v.home_position()


def test_messages_to_another_system_are_ignored():
    p = plan(AP)
    sim = Sim(vehicle(AP))
    other = Address(255, 190, 2, 1)
    before = len(sim.heard)
    for msg in (CommandLong(other, ARM, (1.0,) + (0.0,) * 6), MissionRequestList(other)):
        assert sim.v.receive(msg, sim.now) == []
    out = sim.operate(UploadClient(p.mission, target_system=2))
    assert not out.ok and sim.v.server.lists["mission"] == () and not sim.v.armed
    assert not [m for _, m in sim.heard[before:] if not isinstance(m, (Heartbeat, GlobalPositionInt, MissionCurrent))]
    two = Sim(MockVehicle(firmware=AP, home=HOME, system_id=2))
    assert two.operate(UploadClient(p.mission, target_system=2)).ok
    assert two.command(ARM, 1, target=other).result == 0 and two.v.armed


# -- flying -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("firmware", [AP, PX4])
def test_arm_and_mission_start_fly_the_mission_and_land_at_the_goal(firmware):
    sim, p = uploaded(firmware)
    assert sim.command(ARM, 1).result == 0 and sim.v.armed
    ack = sim.command(MISSION_START)
    assert ack.result == 0 and sim.v.in_auto
    t0 = sim.now  # when the vehicle took the command (and answered it)
    sim.fly()
    reached = [m.seq for _, m in sim.said(MissionItemReached)]
    nav = [it.seq for it in p.mission if it.command in (Cmd.NAV_TAKEOFF, Cmd.NAV_WAYPOINT, Cmd.NAV_LAND)]
    assert reached == (nav[1:] if firmware is AP else nav)  # ArduPilot's home item is not flown
    assert not sim.v.armed and not sim.v.flying and sim.v.mission_state == 5
    assert np.hypot(*(np.array(sim.v.position_enu[:2]) - LAND_PATH[-1, :2])) < 0.3
    assert abs(sim.v.position_enu[2]) < 1e-9
    touchdown = sim.said(MissionItemReached)[-1][0]
    budget = mission_budget(LAND_PATH, op_range_m=1e6, **RATES)
    assert touchdown - t0 == pytest.approx(budget.flight_time_s, rel=0.15)
    assert touchdown - t0 == pytest.approx(budget.flight_time_s, abs=0.3)  # the same kinematics, in fact
    # the take-off is vertical, then the waypoints are passed in order (0.1 s samples at up to 10 m/s)
    track = np.array(sim.v.track)
    climb = track[: int(np.argmax(track[:, 3] >= 20 - 1e-9))]  # the next sample is already under way east
    assert len(climb) > 60 and np.abs(climb[:, 1:3]).max() < 1e-9 and climb[-1, 3] == pytest.approx(20.0, abs=0.3)
    k = 0
    for it in p.mission:
        if it.command == Cmd.NAV_WAYPOINT and not (firmware is AP and it.seq == 0):
            target = np.append(enu_of(it)[:2], it.z)
            d = np.linalg.norm(track[k:, 1:] - target, axis=1)
            assert d.min() < 0.55
            k += int(np.argmin(d))
    assert np.diff(track[:, 0]).max() <= 0.1 + 1e-9 and track[0, 0] == pytest.approx(t0)


# AIR_PATH ends at 35 m: (firmware, the vehicle's return altitude, the altitude it flies home at).
# ArduPilot's default RTL_ALT (15 m) is lower: no climb, no descent; PX4's RTL_RETURN_ALT (60 m)
# and a given 50 m are higher: a vertical climb at the goal first.
@pytest.mark.parametrize("firmware, rtl_alt_m, home_at_m", [(AP, None, 35.0), (PX4, None, 60.0), (AP, 50.0, 50.0),
                                                            (PX4, 10.0, 35.0)])
def test_rtl_ending_climbs_to_the_return_altitude_returns_over_home_and_lands_there(firmware, rtl_alt_m, home_at_m):
    sim, p = uploaded(firmware, "rtl", AIR_PATH, rtl_alt_m=rtl_alt_m)
    sim.command(MISSION_START)  # arms when needed
    t0 = sim.now
    sim.fly()
    track = np.array(sim.v.track)
    assert not sim.v.armed and np.abs(track[-1, 1:]).max() < 0.02
    assert track[:, 3].max() == pytest.approx(home_at_m, abs=1e-9)
    if home_at_m > 35.0:  # the climb is vertical, over the goal (lat/lon to 1e-7 degree: within 2 cm)
        over_goal = track[np.hypot(track[:, 1] - 40, track[:, 2] - 160) < 0.02]
        assert len(over_goal) > 10  # 0.1 s steps at 3 m/s: within 0.3 m of either end
        assert over_goal[:, 3].min() == pytest.approx(35.0, abs=0.3)
        assert over_goal[:, 3].max() == pytest.approx(home_at_m, abs=0.3)
    homeward = track[(track[:, 3] >= home_at_m - 1e-9) & (np.hypot(track[:, 1], track[:, 2]) > 1e-6)]
    assert len(homeward) > 100  # the way home (165 m at 10 m/s, 0.1 s steps) is flown level at that altitude
    over_home = track[np.hypot(track[:, 1], track[:, 2]) < 0.3]
    assert over_home[:, 3].max() == pytest.approx(home_at_m, abs=0.2)  # came back at it (0.1 s samples)
    assert sim.said(MissionItemReached)[-1][1].seq == p.mission[-1].seq
    budget = mission_budget(AIR_PATH, op_range_m=1e6, end="rtl", rtl_alt_m=sim.v.rtl_alt_m, **RATES)
    assert sim.said(MissionItemReached)[-1][0] - t0 == pytest.approx(budget.flight_time_s, abs=0.3)


def test_loiter_ending_holds_with_the_mission_active():
    sim, p = uploaded(PX4, "loiter", AIR_PATH)
    sim.command(MISSION_START)
    sim.run(sim.now + 150)
    assert sim.v.armed and sim.v.flying and sim.v.mission_state == 3
    assert np.allclose(sim.v.position_enu, AIR_PATH[-1], atol=0.02)
    assert p.mission[-1].seq not in [m.seq for _, m in sim.said(MissionItemReached)]
    assert sim.said(MissionCurrent)[-1][1].seq == p.mission[-1].seq


def test_amsl_frame_and_speed_change_are_flown():
    sim, _ = uploaded(AP, "land", LAND_PATH, frame="amsl", cruise_speed_mps=5.0)
    sim.command(MISSION_START)
    sim.fly()
    track = np.array(sim.v.track)
    assert track[:, 3].max() == pytest.approx(35.0, abs=0.2)  # AMSL minus the home altitude
    budget = mission_budget(LAND_PATH, op_range_m=1e6, **{**RATES, "cruise_speed_mps": 5.0})
    assert track[-1, 0] - track[0, 0] == pytest.approx(budget.flight_time_s, rel=0.02)


def test_terrain_frame_is_read_as_above_home():
    sim, _ = uploaded(AP, "land", LAND_PATH, frame="terrain", ground_m=np.zeros(len(LAND_PATH)))
    sim.command(MISSION_START)
    sim.fly()
    assert np.array(sim.v.track)[:, 3].max() == pytest.approx(35.0, abs=0.2)


@pytest.mark.parametrize("firmware", [AP, PX4])
def test_set_mode_auto_while_armed_starts_and_another_mode_pauses(firmware):
    sim, _ = uploaded(firmware)
    assert sim.command(ARM, 1).result == 0
    sim.run(sim.now + 3)
    assert sim.v.position_enu == (0.0, 0.0, 0.0) and not sim.v.flying  # armed, not in AUTO: stays put
    mode = (1, 4, 4) if firmware is PX4 else (1, 3)  # PX4: main mode 4, sub mode 4
    assert sim.command(SET_MODE, *mode).result == 0 and sim.v.in_auto
    sim.run(sim.now + 5)
    assert sim.v.position_enu[2] > 10 and sim.v.mission_state == 3
    assert sim.command(SET_MODE, 1, 5 if firmware is AP else 1 << 16).result == 0  # LOITER / MANUAL
    here = sim.v.position_enu
    sim.run(sim.now + 3)
    assert sim.v.position_enu == here and sim.v.mission_state == 4  # hovering, PAUSED
    assert sim.command(ARM, 0).result == 2 and sim.v.armed  # no disarming in the air
    assert sim.command(SET_MODE, *mode).result == 0
    sim.fly()
    assert sim.v.mission_state == 5 and not sim.v.armed
    assert sim.command(SET_MODE, 0, 3).result == 2  # no MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def test_forced_disarm_in_the_air_drops_the_vehicle():
    sim, _ = uploaded(PX4)
    sim.command(MISSION_START)
    sim.run(sim.now + 4)
    assert sim.v.airborne and sim.command(ARM, 0, 21196).result == 0
    assert not sim.v.armed and sim.v.position_enu[2] == 0.0 and sim.v.mission_state == 2


def test_mission_start_without_a_mission_is_denied_but_arming_is_accepted():
    for firmware in (AP, PX4):
        sim = Sim(vehicle(firmware))
        assert sim.command(MISSION_START).result == 2 and not sim.v.armed
        assert sim.command(ARM, 1).result == 0 and sim.v.armed and not sim.v.flying
        assert sim.command(ARM, 0).result == 0 and not sim.v.armed


def test_set_current_during_the_flight_skips_ahead():
    sim, p = uploaded(PX4)
    sim.command(MISSION_START)
    sim.run(sim.now + 10)
    last = len(p.mission) - 2  # the last waypoint before the landing
    out = sim.operate(SetCurrentClient(last))
    assert out.ok
    replies = [m for _, m in sim.said(MissionCurrent) if m.addr.target_system == 255]
    assert replies[-1].seq == last and replies[-1].mission_state == 3  # the flight's state, not the server's
    sim.fly()
    assert [m.seq for _, m in sim.said(MissionItemReached)] == [0, last, last + 1]


# -- what the vehicle streams -----------------------------------------------------------------------

@pytest.mark.parametrize("firmware", [AP, PX4])
def test_heartbeats_say_firmware_armed_and_mode(firmware):
    sim, _ = uploaded(firmware)
    t = sim.now
    sim.run(t + 3)
    beats = sim.said(Heartbeat, t)
    assert [b for _, b in beats] and len(beats) == 3
    assert np.diff([t for t, _ in beats]) == pytest.approx([1.0, 1.0])
    hb = beats[-1][1]
    assert (hb.mav_type, hb.autopilot) == (2, 3 if firmware is AP else 12)
    assert hb.base_mode & 128 == 0 and hb.custom_mode != AUTO[firmware] and hb.system_status == 3
    sim.command(MISSION_START)
    t = sim.now
    sim.run(t + 2)
    hb = sim.said(Heartbeat, t)[-1][1]
    assert hb.base_mode & 128 and hb.base_mode & 1 and hb.custom_mode == AUTO[firmware] and hb.system_status == 4
    sim.fly()
    t = sim.now
    sim.run(t + 2)
    hb = sim.said(Heartbeat, t)[-1][1]
    assert hb.base_mode & 128 == 0 and hb.custom_mode == AUTO[firmware]  # landed, disarmed, still AUTO


def test_global_position_int_rate_and_contents():
    sim, _ = uploaded(AP)
    t = sim.now
    sim.run(t + 5)
    idle = sim.said(GlobalPositionInt, t)
    assert len(idle) == 5 and np.diff([t for t, _ in idle]) == pytest.approx([1.0] * 4)
    g = idle[-1][1]
    assert (g.lat, g.lon, g.alt_mm, g.relative_alt_mm) == (deg_to_e7(HOME.lat_deg), deg_to_e7(HOME.lon_deg),
                                                            584_000, 0)
    assert (g.vx, g.vy, g.vz) == (0, 0, 0) and g.addr == Address(1, 1)
    assert g.time_boot_ms == round((idle[-1][0] - 100.0) * 1000)
    sim.command(MISSION_START)
    t = sim.now
    sim.run(t + 4)  # climbing at 3 m/s to 20 m
    climb = sim.said(GlobalPositionInt, t)
    assert len(climb) in (19, 20, 21) and np.diff([t for t, _ in climb]) == pytest.approx([0.2] * (len(climb) - 1))
    g = climb[-1][1]
    assert g.vz == -300 and (g.vx, g.vy) == (0, 0) and g.relative_alt_mm == pytest.approx(12_000, abs=1000)
    assert g.alt_mm - g.relative_alt_mm == 584_000
    sim.run(sim.now + 8)  # on the first leg, due east at 10 m/s
    at, g = sim.said(GlobalPositionInt)[-1]
    assert (g.vx, g.vy, g.vz, g.hdg) == (0, 1000, 0, 9000) and g.relative_alt_mm == 20_000
    [sample] = [s for s in sim.v.track if s[0] == pytest.approx(at)]  # the step at the same time comes first
    lat, lon, _ = LocalFrame(HOME).to_wgs84(sample[1:])
    assert (g.lat, g.lon) == (deg_to_e7(float(lat[0])), deg_to_e7(float(lon[0])))


@pytest.mark.parametrize("firmware", [AP, PX4])
def test_mission_current_streams_seq_total_and_state(firmware):
    sim, p = uploaded(firmware)
    t = sim.now
    sim.run(t + 3)
    idle = [m for _, m in sim.said(MissionCurrent, t)]
    total = len(p.mission) - (1 if firmware is AP else 0)  # ArduPilot leaves home out
    assert len(idle) == 3 and {(m.seq, m.total, m.mission_state) for m in idle} == {(0, total, 2)}
    sim.command(MISSION_START)
    sim.fly()
    reached = sim.said(MissionItemReached)
    currents = sim.said(MissionCurrent)
    for at, r in reached[:-1]:  # a new current item is told at once, not at the next 1 Hz tick
        assert any(t == at and m.seq > r.seq for t, m in currents)
    assert currents[-1][1].mission_state == 5 and currents[-1][1].seq == p.mission[-1].seq
    assert {m.mission_state for _, m in currents} >= {2, 3, 5}


def test_empty_vehicle_says_no_mission_and_never_finishes():
    sim = Sim(vehicle(PX4))
    sim.run(sim.now + 2)
    assert {m.mission_state for _, m in sim.said(MissionCurrent)} == {1}
    assert sim.v.done is False and sim.v.outcome is None and sim.v.deadline_s is not None
    v = vehicle(PX4)
    assert v.deadline_s is None and v.poll(0.0) == [] and v.receive(MissionRequestList(GCS), 0.0) == []
    with pytest.raises(ValueError):
        vehicle(PX4, cruise_speed_mps=0.0)
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError):
            vehicle(PX4, rtl_alt_m=bad)


def test_auto_then_arm_flies_and_hovers_after_a_last_waypoint():
    up = MissionItem(seq=1, frame=3, command=Cmd.NAV_TAKEOFF, z=10.0)  # lat/lon 0/0: where the vehicle is
    north = MissionItem(seq=2, frame=3, command=Cmd.NAV_WAYPOINT, x=deg_to_e7(HOME.lat_deg + 2e-4),
                        y=deg_to_e7(HOME.lon_deg), z=10.0)
    items = [MissionItem(seq=0, frame=0, command=Cmd.NAV_WAYPOINT, current=1), up, north]
    sim = Sim(vehicle(AP))
    assert sim.v.start(sim.now) == []  # started once only
    assert sim.operate(UploadClient(items)).ok
    assert sim.command(SET_MODE, 1, 3).result == 0 and sim.v.in_auto and not sim.v.flying
    assert sim.command(ARM, 1).result == 0  # arming in AUTO starts the mission
    sim.run(sim.now + 30)
    assert [m.seq for _, m in sim.said(MissionItemReached)] == [1, 2]
    assert sim.v.armed and sim.v.flying and sim.v.mission_state == 5  # COMPLETE, hovering over the waypoint
    assert np.allclose(sim.v.position_enu, np.append(enu_of(north)[:2], 10.0))
    assert sim.command(MISSION_START).result == 0  # starts over: both items are reached at once
    sim.run(sim.now + 1)
    assert [m.seq for _, m in sim.said(MissionItemReached)] == [1, 2, 1, 2]


# -- a reboot (power cycle) -------------------------------------------------------------------------

def same(a, b) -> bool:
    return len(a) == len(b) and all(x.same_as(y) for x, y in zip(a, b))


@pytest.mark.parametrize("firmware", [AP, PX4])
def test_a_reboot_in_the_air_drops_the_vehicle_and_it_boots_disarmed_in_its_initial_mode(firmware):
    sim, p = uploaded(firmware)
    sim.command(MISSION_START)
    sim.run(sim.now + 20)
    assert sim.v.airborne and sim.v.mission_state == 3
    east, north, _ = sim.v.position_enu
    assert math.hypot(east, north) > 50  # well away from home
    t = sim.now
    sim.v.reboot(t)
    assert sim.v.events[-1] == f"{t:.1f} s: power cycled in the air: fell to the ground"
    assert sim.v.position_enu == (east, north, 0.0) and not sim.v.flying
    sim.run(t + 3)
    assert sim.v.position_enu == (east, north, 0.0)  # no mission runs: it stays where it fell
    beats = [m for _, m in sim.said(Heartbeat, t)]
    assert len(beats) == 3 and all(b.base_mode & 128 == 0 and b.custom_mode == INITIAL[firmware]
                                   and b.system_status == 3 for b in beats)
    assert {(m.seq, m.mission_state, m.mission_mode) for _, m in sim.said(MissionCurrent, t)} == {(0, 2, 2)}
    at, g = sim.said(GlobalPositionInt, t)[-1]
    assert g.time_boot_ms == round((at - t) * 1000) and g.relative_alt_mm == 0 and (g.vx, g.vy, g.vz) == (0, 0, 0)
    lat, lon, _ = LocalFrame(HOME).to_wgs84([(east, north, 0.0)])
    assert (g.lat, g.lon) == (deg_to_e7(float(lat[0])), deg_to_e7(float(lon[0])))
    assert np.diff([t for t, _ in sim.said(GlobalPositionInt, t)]) == pytest.approx([1.0, 1.0])  # disarmed rate
    # The mission survived the power cycle and starts again from the top: take-off where it stands.
    assert same(sim.v.server.lists["mission"], p.mission)
    mark = len(sim.said(MissionItemReached))
    assert sim.command(MISSION_START).result == 0
    sim.fly()
    reached = [m.seq for _, m in sim.said(MissionItemReached)[mark:]]
    nav = [it.seq for it in p.mission if it.command in (Cmd.NAV_TAKEOFF, Cmd.NAV_WAYPOINT, Cmd.NAV_LAND)]
    assert reached == (nav[1:] if firmware is AP else nav)
    assert not sim.v.armed and np.hypot(*(np.array(sim.v.position_enu[:2]) - LAND_PATH[-1, :2])) < 0.3


def test_a_reboot_on_the_ground_after_landing_keeps_the_vehicle_where_it_landed():
    sim, _ = uploaded(PX4)
    sim.command(MISSION_START)
    sim.fly()
    assert sim.v.mission_state == 5
    here = sim.v.position_enu
    sim.v.reboot(sim.now)
    assert sim.v.position_enu == here and sim.v.mission_state == 2 and not sim.v.armed
    assert sim.v.events[-1].endswith("s: power cycled")


@pytest.mark.parametrize("firmware", [AP, PX4])
def test_a_reboot_mid_upload_fails_the_upload_and_keeps_what_the_storage_kept(firmware):
    p = plan(firmware)
    sim = Sim(vehicle(firmware))
    sim.machine = client = UploadClient(p.mission, timing=Timing(1.0, 0.2, 3))
    sim.send(client.start(sim.now), "vehicle")
    sim.run(sim.now + 10, lambda: any(isinstance(m, (MissionRequest, MissionRequestInt)) and m.seq == 3
                                      for _, m in sim.heard))
    assert sim.v.server.busy
    sim.v.reboot(sim.now)
    assert not sim.v.server.busy
    sim.run(sim.now + 30, lambda: client.done)
    # The station sends item 3 as asked (the request left before the power went), and then again:
    # the rebooted vehicle never answers, so the upload fails instead of finishing an old transfer.
    assert client.done and not client.outcome.ok, client.outcome
    held = sim.v.server.lists["mission"]
    assert same(held, p.mission[:3]) if firmware is AP else held == ()  # itemwise vs atomic
    assert "lost to a power cycle while waiting for item 3" in sim.v.server.events[-1]


def test_an_upload_does_not_get_a_mission_current_per_item():
    """MISSION_CURRENT comes at 1 Hz and when the current item or the mission state changes, not
    each time an item-by-item upload stores one more item."""
    path = np.vstack([LAND_PATH[:2], np.column_stack([np.linspace(10, 400, 60), np.arange(60) % 2 * 5.0, np.full(60, 20.0)]),
                      [[400, 0, 0]]])
    p = plan(AP, "land", path)
    sim = Sim(vehicle(AP))
    t0 = sim.now
    out = sim.operate(UploadClient(p.mission))
    assert out.ok and len(p.mission) > 60
    currents = sim.said(MissionCurrent, since=t0)
    assert len(currents) <= (sim.now - t0) + 3, (len(currents), sim.now - t0)
