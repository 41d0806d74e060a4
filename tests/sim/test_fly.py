"""Flying the stored mission: ``FlyClient`` against ``MockVehicle`` in fake time, and ``plan --upload
sim --fly`` / ``fly --connect`` against the embedded mock on real 127.0.0.1 UDP."""

from __future__ import annotations

import heapq
import io
import itertools
import json
import random
import textwrap
from dataclasses import replace

import numpy as np
import pytest

from uavpath_mission.cli import fly_cmd
from uavpath_mission.cli.main import main
from uavpath_mission.geo.frames import Home
from uavpath_mission.link.client import UploadClient
from uavpath_mission.link.fly import FlyClient
from uavpath_mission.link.messages import Address, CommandAck, CommandLong, GlobalPositionInt
from uavpath_mission.mission import qgc_plan
from uavpath_mission.mission.build import MissionPolicy, build_mission
from uavpath_mission.mission.items import Cmd, Firmware
from uavpath_mission.sim.runner import embedded
from uavpath_mission.sim.vehicle import MockVehicle

HOME = Home(47.397742, 8.545594, 488.0)
PATH = np.array([[0, 0, 0], [0, 0, 10], [40, 0, 10], [40, 30, 15], [40, 30, 0]], float)


def pump(vehicle, machine, now=10.0, t_max=300.0):
    """Run ``machine`` against ``vehicle``; every message arrives 10 ms after it was sent."""
    queue, n = [], itertools.count()

    def send(msgs, to, t):
        for m in msgs:
            heapq.heappush(queue, (t + 0.01, next(n), to, m))

    if vehicle._boot_s is None:
        send(vehicle.start(now), "gcs", now)
    send(machine.start(now), "vehicle", now)
    while not machine.done:
        times = [t for t in (vehicle.deadline_s, machine.deadline_s, queue[0][0] if queue else None) if t is not None]
        now = min(times)
        assert now < t_max, "no outcome in time"
        while queue and queue[0][0] <= now:
            _, _, to, m = heapq.heappop(queue)
            if to == "vehicle":
                send(vehicle.receive(m, now), "gcs", now)
            elif not machine.done:
                send(machine.receive(m, now), "vehicle", now)
        if vehicle.deadline_s <= now:
            send(vehicle.poll(now), "gcs", now)
        if machine.deadline_s is not None and machine.deadline_s <= now and not machine.done:
            send(machine.poll(now), "vehicle", now)
    return machine.outcome, now


def uploaded(firmware=Firmware.ARDUPILOT, end="land", path=PATH):
    plan = build_mission(path, HOME, MissionPolicy(firmware=firmware, end=end))
    v = MockVehicle(firmware=firmware, home=HOME)
    out, now = pump(v, UploadClient(plan.mission))
    assert out.ok, out.message
    return v, plan, now


def test_fly_client_flies_the_mission_to_completion_and_lands():
    for firmware in Firmware:
        v, plan, now = uploaded(firmware)
        fly = FlyClient(time_limit_s=120.0, last_seq_is_total=firmware is Firmware.ARDUPILOT)
        out, _ = pump(v, fly, now)
        assert out.ok, out.message
        assert fly.landed and not v.armed
        nav = [it.seq for it in plan.mission if it.command in (Cmd.NAV_TAKEOFF, Cmd.NAV_WAYPOINT, Cmd.NAV_LAND)
               and not (firmware is Firmware.ARDUPILOT and it.seq == 0)]
        assert fly.reached == nav
        assert len(fly.samples) > 20 and abs(fly.samples[-1][4]) < 100  # ends on the ground (relative alt, mm)


def test_loiter_ending_stops_after_holding():
    v, _, now = uploaded(end="loiter", path=PATH[:-1])
    fly = FlyClient(time_limit_s=120.0, hold_s=2.0)
    out, _ = pump(v, fly, now)
    assert out.ok and "holding" in out.message and v.armed


def test_time_limit_ends_the_flight_not_ok():
    v, _, now = uploaded(end="loiter", path=PATH[:-1])
    out, _ = pump(v, FlyClient(time_limit_s=8.0, hold_s=100.0), now)
    assert not out.ok and "time limit" in out.message


def test_denied_arm_and_denied_start_are_not_ok():
    class Refuses:  # a vehicle that denies arming
        _boot_s, deadline_s = 0.0, 1e9

        def receive(self, m, now):
            return [CommandAck(Address(1, 1, 255, 190), m.command, 2)] if isinstance(m, CommandLong) else []

        def poll(self, now):
            return []

    out, _ = pump(Refuses(), FlyClient(time_limit_s=10.0))
    assert not out.ok and "COMPONENT_ARM_DISARM (400): DENIED" in out.message
    empty = MockVehicle(firmware=Firmware.PX4, home=HOME)  # no mission: MISSION_START is denied
    out, _ = pump(empty, FlyClient(time_limit_s=10.0))
    assert not out.ok and "MISSION_START (300): DENIED" in out.message


def test_a_lost_ack_to_mission_start_does_not_start_the_mission_twice():
    """Every COMMAND_ACK to MISSION_START is lost: the mission seen running is the acceptance, so
    the client neither gives up nor sends a late copy that would start the landed vehicle again."""
    v, plan, now = uploaded(Firmware.PX4)

    class AckLost:
        def __init__(self, inner):
            self.inner = inner

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def receive(self, m, now_s):
            return [x for x in self.inner.receive(m, now_s) if not (isinstance(x, CommandAck) and x.command == 300)]

    client = FlyClient(time_limit_s=200.0)
    out, _ = pump(AckLost(v), client, now=now)
    assert out.ok and client.landed, out.message
    nav = [it.seq for it in plan.mission if it.command in (Cmd.NAV_TAKEOFF, Cmd.NAV_WAYPOINT, Cmd.NAV_LAND)]
    assert client.reached == nav
    airborne = np.array(v.track)[:, 3] > 0.05
    assert int(np.sum(airborne[1:] & ~airborne[:-1])) == 1 and not airborne[-1]  # one take-off, one landing


class Jittery:
    """The vehicle behind a link that holds each GLOBAL_POSITION_INT back 0-0.6 s and sends a
    third of them twice: at 5 Hz, positions overtake each other."""

    def __init__(self, inner, seed: int):
        self.inner, self.rng, self.held, self.n = inner, random.Random(seed), [], itertools.count()

    @property
    def _boot_s(self):
        return self.inner._boot_s

    @property
    def deadline_s(self):
        return min([self.inner.deadline_s] + ([self.held[0][0]] if self.held else []))

    def start(self, now):
        return self._pass(self.inner.start(now), now)

    def receive(self, m, now):
        return self._pass(self.inner.receive(m, now), now)

    def poll(self, now):
        return self._pass(self.inner.poll(now) if self.inner.deadline_s <= now else [], now)

    def _pass(self, msgs, now):
        out = [m for m in msgs if not isinstance(m, GlobalPositionInt)]
        for m in msgs:
            for _ in range(2 if isinstance(m, GlobalPositionInt) and self.rng.random() < 1 / 3 else 1):
                if isinstance(m, GlobalPositionInt):
                    heapq.heappush(self.held, (now + self.rng.uniform(0.0, 0.6), next(self.n), m))
        while self.held and self.held[0][0] <= now:
            out.append(heapq.heappop(self.held)[2])
        return out


def test_positions_out_of_order_or_twice_go_into_the_track_by_the_vehicles_clock():
    class Seeing(FlyClient):
        seen: list = []

        def receive(self, m, now_s):
            if isinstance(m, GlobalPositionInt) and self._started and not self.done:
                self.seen.append(m)
            return super().receive(m, now_s)

    for firmware in Firmware:
        v, plan, now = uploaded(firmware)
        fly = Seeing(time_limit_s=120.0, last_seq_is_total=firmware is Firmware.ARDUPILOT)
        fly.seen = []
        out, _ = pump(Jittery(v, seed=7), fly, now)
        assert out.ok and fly.landed, out.message
        times = [m.time_boot_ms for m in fly.seen]
        assert any(b < a for a, b in zip(times, times[1:])) and len(set(times)) < len(times)  # it did happen
        by_clock = sorted({m.time_boot_ms: m for m in fly.seen}.values(), key=lambda m: m.time_boot_ms)
        assert [s[1:] for s in fly.samples] == [(m.lat, m.lon, m.alt_mm, m.relative_alt_mm) for m in by_clock]
        _, off_m, _ = fly_cmd.track_enu(fly.samples, HOME, plan.mission, firmware)
        assert off_m < 0.05


def test_silence_retries_then_gives_up():
    class Silent:
        _boot_s, deadline_s = 0.0, 1e9
        heard = 0

        def receive(self, m, now):
            self.heard += isinstance(m, CommandLong)
            return []

        def poll(self, now):
            return []

    s = Silent()
    out, _ = pump(s, FlyClient(time_limit_s=60.0))
    assert not out.ok and "no answer" in out.message and s.heard == 6


SMALL = """\
name = "tiny"
description = "a tiny 3-D world for the fly tests"
dimensions = 3
start = [0.0, 0.0, 0.0]
goal = [24.0, 20.0, 3.0]

[home]
lat_deg = 47.397742
lon_deg = 8.545594
alt_amsl_m = 488.0

[bounds]
min = [-2.0, -2.0, 0.0]
max = [{xmax}, 28.0, 12.0]

[[obstacles]]
type = "sphere"
center = [12.0, 10.0, 3.0]
radius_m = 3.0

[vehicle]
op_range_m = 500.0
cruise_speed_mps = 10.0
safety_margin_m = 0.5

[planner]
algorithm = "boa"
population = 20
iterations = 40
max_waypoints = 3
seed = 1
"""


def run_cli(argv):
    out, err = io.StringIO(), io.StringIO()
    return main(argv, out, err), out.getvalue(), err.getvalue()


def test_plan_upload_sim_fly_validates_the_flown_track(tmp_path):
    scenario = tmp_path / "tiny.toml"
    scenario.write_text(SMALL.format(xmax=28.0))
    code, out, err = run_cli(["plan", str(scenario), "--out", str(tmp_path / "out"), "--upload", "sim", "--fly",
                              "--json"])
    assert code == 0, err
    fly = json.loads(out)["fly"]
    assert fly["validation"] == {"ok": True, "violations": []}, fly
    assert fly["landed"] and fly["reached"] and fly["samples"] > 5 and fly["length_m"] > 30
    assert fly["simulated"] and fly["min_solid_clearance_m"] >= 0.5
    line = fly_cmd.fly_line(fly)
    assert "landed" in line and "validator accepts the track" in line and "m to solids" in line


def test_fly_refuses_sim_and_rejects_a_track_that_leaves_the_world(tmp_path):
    code, _, err = run_cli(["fly", "--connect", "sim"])
    assert code == 2 and "plan SCENARIO --upload sim --fly" in err
    scenario = tmp_path / "tiny.toml"
    scenario.write_text(SMALL.format(xmax=28.0))
    code, _, err = run_cli(["plan", str(scenario), "--out", str(tmp_path / "out")])
    assert code == 0, err
    narrow = tmp_path / "narrow.toml"  # the same world cut off at x = 10: the mission flies out of it
    narrow.write_text(SMALL.format(xmax=10.0).replace("[24.0, 20.0, 3.0]", "[8.0, 20.0, 3.0]"))
    runner, conn = embedded(Firmware.ARDUPILOT, HOME)
    try:
        connect = ["--connect", f"udpout:{conn.host}:{conn.port}"]
        code, _, err = run_cli(["upload", str(tmp_path / "out" / "tiny.plan"), *connect])
        assert code == 0, err
        code, out, err = run_cli(["fly", *connect, "--scenario", str(narrow), "--json"])
    finally:
        runner.stop()
    assert code == 1, err
    assert "the flown track is not valid" in err and "outside the bounds" in err
    assert json.loads(out)["validation"]["ok"] is False


def test_fly_without_a_mission_fails(tmp_path):
    runner, conn = embedded(Firmware.PX4, HOME)
    try:
        code, _, err = run_cli(["fly", "--connect", f"udpout:{conn.host}:{conn.port}", "--time-limit", "5"])
    finally:
        runner.stop()
    assert code == 1 and "no mission" in err


def test_plan_fly_needs_upload(tmp_path):
    scenario = tmp_path / "tiny.toml"
    scenario.write_text(textwrap.dedent(SMALL.format(xmax=28.0)))
    code, _, err = run_cli(["plan", str(scenario), "--fly"])
    assert code == 2 and "--fly needs --upload" in err


def test_a_2d_mission_flies_and_its_track_passes_with_the_pad_legs_vertical():
    """In a 2-D world the climb and the descent are outside its one-altitude bounds: they are the
    vertical pad legs, and the cruise between them is checked at the world's altitude."""
    import io
    import json
    from pathlib import Path

    from uavpath_mission.cli.main import main

    scenario = Path(__file__).resolve().parents[2] / "missions" / "fig08_circles_2d.toml"
    out, err = io.StringIO(), io.StringIO()
    code = main(["plan", str(scenario), "--iterations", "30", "--json", "--upload", "sim", "--fly",
                 "--sim-speed", "5"], stdout=out, stderr=err)
    assert code == 0, err.getvalue()
    fly = json.loads(out.getvalue())["fly"]
    assert fly["landed"] and fly["validation"]["ok"], fly
    assert fly["min_solid_clearance_m"] >= 0.5 - 1e-3  # the margin of fig08


def test_fly_refuses_a_vehicle_already_armed_instead_of_joining_its_flight(tmp_path):
    scenario = tmp_path / "tiny.toml"
    scenario.write_text(SMALL.format(xmax=28.0))
    assert run_cli(["plan", str(scenario), "--out", str(tmp_path / "out")])[0] == 0
    runner, conn = embedded(Firmware.ARDUPILOT, HOME)
    try:
        connect = ["--connect", f"udpout:{conn.host}:{conn.port}"]
        assert run_cli(["upload", str(tmp_path / "out" / "tiny.plan"), *connect])[0] == 0
        code, _, err = run_cli(["fly", *connect, "--time-limit", "2"])  # ends with the vehicle in the air
        assert code == 1 and "time limit" in err, err
        code, out, err = run_cli(["fly", *connect, "--scenario", str(scenario)])
    finally:
        runner.stop()
    # Joined now, the track of the rest of the flight, its gaps filled with the route, would have
    # passed for the whole flight.
    assert code == 1 and out == ""
    assert err == (f"error: udpout:{conn.host}:{conn.port}: the vehicle is already armed (flying, or ready to): "
                   "fly arms it on the ground and watches the whole mission; land or disarm it first\n")


def test_a_flight_that_never_reaches_the_goal_is_not_accepted(tmp_path):
    scenario = tmp_path / "tiny.toml"
    scenario.write_text(SMALL.format(xmax=28.0))
    assert run_cli(["plan", str(scenario), "--out", str(tmp_path / "out")])[0] == 0
    plan = qgc_plan.load(tmp_path / "out" / "tiny.plan")
    # What a refused upload can leave on ArduPilot: home, the take-off and the speed change.
    partial = tmp_path / "partial.plan"
    qgc_plan.save(replace(plan, mission=plan.mission[:3]), partial)
    runner, conn = embedded(Firmware.ARDUPILOT, HOME, speed=20.0)
    try:
        connect = ["--connect", f"udpout:{conn.host}:{conn.port}"]
        assert run_cli(["upload", str(partial), *connect])[0] == 0
        code, out, err = run_cli(["fly", *connect, "--scenario", str(scenario), "--json", "--time-limit", "30"])
    finally:
        runner.stop()
    assert code == 1, err
    assert json.loads(out)["validation"]["ok"] is True  # clear of everything, and still not the scenario
    assert err.startswith("error: ") and "the flight missed the scenario's goal: the track came no closer than" in err
    assert err.count("\n") == 1


def test_plan_rtl_upload_sim_fly_flies_the_return_the_export_checked(tmp_path):
    """SMALL's ceiling is 12 m: ArduPilot's default RTL_ALT (15 m) is refused; with the vehicle's
    own 8 m the export passes, the embedded mock (given the same 8 m) climbs to it at the goal and
    flies home there, and the flown-track check finds every position on that route."""
    scenario = tmp_path / "tiny.toml"
    scenario.write_text(SMALL.format(xmax=28.0))
    code, _, err = run_cli(["plan", str(scenario), "--end", "rtl"])
    assert code == 2 and "RTL_ALT = 15 m" in err and "outside the bounds" in err, err
    code, out, err = run_cli(["plan", str(scenario), "--end", "rtl", "--rtl-alt", "8", "--upload", "sim", "--fly",
                              "--sim-speed", "20", "--json"])
    assert code == 0, err
    summary = json.loads(out)
    fly = summary["fly"]
    assert fly["validation"] == {"ok": True, "violations": []} and fly["landed"], fly
    assert fly["max_offset_m"] < 0.05 and fly["start_miss_m"] < 0.05  # on the route; landed back on the pad
    # The flight is the range estimate's, with the climb from the goal's 3 m to 8 m and the 5 m more
    # of descent at the pad (10 m in all; 5 Hz samples of the pad legs make a few decimetres).
    assert summary["mission"]["rtl_alt_m"] == 8.0
    assert fly["length_m"] == pytest.approx(summary["mission"]["length_m"], abs=0.5)


def test_the_flown_track_check_uses_the_vehicles_return_altitude(tmp_path):
    """On real UDP: a mock whose RTL_ALT is the scenario's vehicle.rtl_alt_m flies the checked
    return (its track level at that altitude on the way home); a mock left at the firmware's
    default climbs above the ceiling instead, and the track check says so."""
    scenario = tmp_path / "tiny.toml"
    scenario.write_text(SMALL.format(xmax=28.0).replace("[vehicle]\n", "[vehicle]\nrtl_alt_m = 8.0\n"))
    code, out, err = run_cli(["plan", str(scenario), "--end", "rtl", "--out", str(tmp_path / "out"), "--json"])
    assert code == 0, err
    mission = tmp_path / "out" / "tiny.plan"
    results = []
    for rtl_alt_m in (8.0, None):
        runner, conn = embedded(Firmware.ARDUPILOT, HOME, speed=20.0, rtl_alt_m=rtl_alt_m)
        try:
            connect = ["--connect", f"udpout:{conn.host}:{conn.port}"]
            assert run_cli(["upload", str(mission), *connect])[0] == 0
            results.append(run_cli(["fly", *connect, "--scenario", str(scenario), "--json", "--time-limit", "60"]))
            track = np.array(runner.vehicle.track)[:, 1:]
        finally:
            runner.stop()
        home_at_m = 8.0 if rtl_alt_m is not None else 15.0  # ArduPilot's default RTL_ALT
        assert track[:, 2].max() == pytest.approx(home_at_m, abs=1e-6)
        homeward = track[np.abs(track[:, 2] - home_at_m) < 1e-6]
        assert np.ptp(homeward[:, 0]) > 20.0  # flown level at that altitude from over the goal to the pad
    (code, out, err), (code_default, out_default, err_default) = results
    assert code == 0, err
    assert json.loads(out)["max_offset_m"] < 0.05
    assert code_default == 1 and err_default.count("\n") == 1
    assert "the flown track is not valid" in err_default and "outside the bounds" in err_default, err_default


FLAT_2D = """\
name = "flat2d"
dimensions = 2
altitude_m = 10.0
start = [0.0, 0.0]
goal = [20.0, 20.0]

[home]
lat_deg = 47.397742
lon_deg = 8.545594
alt_amsl_m = 488.0

[bounds]
min = [-2.0, -2.0]
max = [22.0, 22.0]

[[obstacles]]
type = "circle"
center = [4.0, 16.0]
radius_m = 2.0

[vehicle]
safety_margin_m = 0.5

[planner]
population = 12
iterations = 20
max_waypoints = 2
"""


def test_a_2d_rtl_returns_at_the_worlds_altitude_or_is_refused(tmp_path):
    """A 2-D world describes one altitude (10 m here): ArduPilot's default RTL_ALT would fly the
    way home level at 15 m, above it, which the flown-track check would reject; so the export
    refuses it and names the option that makes the vehicle return at the world's altitude."""
    scenario = tmp_path / "flat2d.toml"
    scenario.write_text(FLAT_2D)
    code, out, err = run_cli(["plan", str(scenario), "--end", "rtl", "--out", str(tmp_path / "out")])
    assert code == 2 and out == "" and not (tmp_path / "out").exists()
    assert err.count("\n") == 1 and "altitude_m 10 m" in err and "--rtl-alt 10 or lower" in err, err
    code, out, err = run_cli(["plan", str(scenario), "--end", "rtl", "--rtl-alt", "10", "--upload", "sim", "--fly",
                              "--sim-speed", "20", "--json"])
    assert code == 0, err
    fly = json.loads(out)["fly"]
    assert fly["validation"]["ok"] and fly["landed"] and fly["max_offset_m"] < 0.05, fly


def test_fly_checks_its_return_altitude_option():
    for bad in ("-1", "inf", "x"):
        code, _, err = run_cli(["fly", "--connect", "udpout:127.0.0.1:9", "--rtl-alt", bad])
        assert code == 2 and "--rtl-alt" in err and err.count("\n") == 1, err
