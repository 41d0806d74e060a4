"""A mock multicopter (ArduPilot or PX4 flavour) as a sans-IO machine (see ``link.machine``).

``MockVehicle`` wraps a :class:`~uavpath_mission.link.server.VehicleMissionServer` (mission, fence
and rally protocol with its request-kind, storage, capacity and refusal switches) and adds what a
ground station sees of a flying vehicle: HEARTBEAT and MISSION_CURRENT at 1 Hz (and MISSION_CURRENT
on change), GLOBAL_POSITION_INT at 5 Hz while armed (1 Hz otherwise), COMMAND_LONG arm/disarm, set
mode and mission start, and a kinematic flight of the stored mission. No socket, no clock: call
``start(now_s)`` once, ``receive(message, now_s)`` per arrival and ``poll(now_s)`` at ``deadline_s``,
send what they return. It never finishes. Messages to another system id are ignored.

Flight model, in the ENU metres of ``LocalFrame(home)`` (z above home; it starts on the ground at
``pad_enu``, home by default): a step every 0.1 s while flying; time left in a step after reaching an item goes on to the
next, so flight time does not depend on the step. A leg takes as long as its slowest axis
(horizontal at the mission speed, climb/descent at their rates), flown straight at constant
velocity, as ``mission.energy.mission_budget`` assumes; points are reached exactly (inside any
acceptance radius, so the item's param2 is not used). TAKEOFF climbs vertically where it is;
WAYPOINT flies to the item (lat/lon 0/0: here); DO_CHANGE_SPEED (param2 > 0) sets the speed; other
DO/unknown commands, fence and rally items and ArduPilot's home (seq 0) are skipped. LAND flies at
the current altitude over its point (0/0: here), descends to the item's altitude (the ground) and
disarms; RETURN_TO_LAUNCH climbs straight up to its return altitude ``rtl_alt_m`` above where it
armed (the firmware's default RTL_ALT 15 m / RTL_RETURN_ALT 60 m unless given) when it is lower, flies
over where it armed at that altitude, descends, disarms (``mission.route.rtl_legs``). The legs of each
item are ``mission.route.item_legs``, the flown-track check's and the export's route check's too.
LOITER_UNLIM flies to its point and holds (the mission stays ACTIVE). Frames 0/5 are AMSL, 3/6 above
home; the mock has no terrain model, so 10/11 (above terrain) are read as above home.
MISSION_ITEM_REACHED(seq) for each completed NAV command (LAND/RTL on touchdown; a loiter never).
After the last item the mission is COMPLETE and the vehicle hovers (or stands, after a landing).
In another mode than AUTO it hovers and the mission is PAUSED.

Commands: ARM_DISARM (400; disarm in the air DENIED unless param2 = 21196, then it drops to the
ground), DO_SET_MODE (176; param1 must have MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = custom
mode; PX4: param2 < 256 is the main mode, param3 the sub mode): AUTO starts the mission if armed;
MISSION_START (300; param1 > 0: first item) arms, sets AUTO and starts, DENIED without a mission.
REQUEST_MESSAGE (512) with param1 242 sends HOME_POSITION (the mock's fixed home) and ACK ACCEPTED,
as both firmwares do; any other message id gets ACK UNSUPPORTED. The PX4 flavour also streams
HOME_POSITION unasked, as PX4 does: once its home is set (at start, and after a reboot; the mock's
home never changes after that) and then at PX4's default 0.5 Hz. The rest goes to the server (it
answers DO_SET_MISSION_CURRENT).

``reboot(now_s)`` is a power cycle: the server's ``power_cycle`` (the lists stay as stored, the
transfer in progress is lost), and the vehicle comes back where it is, on the ground (in the air
it falls), disarmed, in its initial mode, no mission running, its streams and uptime restarted.
"""

from __future__ import annotations

import math
from dataclasses import replace

from ..geo.frames import Home, LocalFrame
from ..link.messages import (
    MAV_CMD_REQUEST_MESSAGE,
    MAVLINK_MSG_ID_HOME_POSITION,
    Address,
    CommandAck,
    CommandLong,
    GlobalPositionInt,
    Heartbeat,
    HomePosition,
    Message,
    MissionCurrent,
    MissionItemReached,
)
from ..link.server import VehicleMissionServer
from ..mission.items import Cmd, Firmware, MissionItem, deg_to_e7
from ..mission.route import item_legs, return_alt_m

MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE, MAV_CMD_MISSION_START = 400, 176, 300
MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED = 0, 2, 3
FORCE_DISARM_MAGIC = 21196.0
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_MODE_FLAG_AUTO_ENABLED, MAV_MODE_FLAG_SAFETY_ARMED = 1, 4, 128
MAV_STATE_STANDBY, MAV_STATE_ACTIVE = 3, 4
MAV_TYPE_QUADROTOR = 2
NO_MISSION, NOT_STARTED, ACTIVE, PAUSED, COMPLETE = 1, 2, 3, 4, 5  # MISSION_STATE
ARDUCOPTER_STABILIZE, ARDUCOPTER_AUTO = 0, 3
PX4_MANUAL, PX4_AUTO_MISSION = 1 << 16, (4 << 16) | (4 << 24)  # PX4: main mode in byte 2, sub mode in byte 3
AUTO_MODE = {Firmware.ARDUPILOT: ARDUCOPTER_AUTO, Firmware.PX4: PX4_AUTO_MISSION}
INITIAL_MODE = {Firmware.ARDUPILOT: ARDUCOPTER_STABILIZE, Firmware.PX4: PX4_MANUAL}
REQUEST_KIND = {Firmware.ARDUPILOT: "legacy", Firmware.PX4: "int"}  # ArduPilot asks with MISSION_REQUEST
PHYSICS_DT_S = 0.1
HEARTBEAT_PERIOD_S = 1.0
POSITION_PERIOD_S = {True: 0.2, False: 1.0}  # armed, disarmed
HOME_PERIOD_S = {Firmware.PX4: 2.0}  # PX4's HOME_POSITION stream (0.5 Hz); the ArduPilot flavour: when asked
ON_GROUND_M = 0.05
NAV_REACHED = frozenset({Cmd.NAV_TAKEOFF, Cmd.NAV_WAYPOINT, Cmd.NAV_LAND, Cmd.NAV_RETURN_TO_LAUNCH})


def _int16(v: float) -> int:
    return max(-32768, min(32767, round(v)))


def _next(due_s: float, period_s: float, now_s: float) -> float:
    """The next tick of a periodic stream after ``now_s`` (on the old grid unless the caller was late)."""
    return due_s + period_s if due_s + period_s > now_s else now_s + period_s


class MockVehicle:
    """A simulated ArduPilot or PX4 quadrotor behind MAVLink messages, in caller-supplied time."""

    done = False  # a vehicle never finishes
    outcome = None

    def __init__(self, *, firmware: Firmware, home: Home, system_id: int = 1, component_id: int = 1,
                 request_kind: str | None = None, storage: str | None = None, capacity: int = 700,
                 cruise_speed_mps: float = 10.0, climb_rate_mps: float = 3.0, descent_rate_mps: float = 1.5,
                 refuse: dict[int, int] | None = None, pad_enu: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 rtl_alt_m: float | None = None) -> None:
        if not all(math.isfinite(v) and v > 0 for v in (cruise_speed_mps, climb_rate_mps, descent_rate_mps)):
            raise ValueError("cruise speed, climb and descent rates must be finite numbers > 0")
        if rtl_alt_m is not None and not (math.isfinite(rtl_alt_m) and rtl_alt_m >= 0):
            raise ValueError("the RTL return altitude must be a finite number >= 0")
        self.rtl_alt_m = return_alt_m(firmware, rtl_alt_m)  # its RTL_ALT / RTL_RETURN_ALT, in metres
        self.firmware, self.home = firmware, home
        self.system_id, self.component_id = system_id, component_id
        self.cruise_speed_mps, self.climb_rate_mps = cruise_speed_mps, climb_rate_mps
        self.descent_rate_mps = descent_rate_mps
        home_item = MissionItem(seq=0, frame=0, command=Cmd.NAV_WAYPOINT, x=deg_to_e7(home.lat_deg),
                                y=deg_to_e7(home.lon_deg), z=float(home.alt_amsl_m))  # ArduPilot's seq 0
        self.server = VehicleMissionServer(system_id=system_id, component_id=component_id, firmware=firmware,
                                           request_kind=request_kind or REQUEST_KIND[firmware], storage=storage,
                                           capacity=capacity, refuse=refuse,
                                           home=home_item if firmware is Firmware.ARDUPILOT else None)
        self.frame = LocalFrame(home)
        self.armed, self.mode = False, INITIAL_MODE[firmware]  # mode: HEARTBEAT custom_mode
        self.speed_mps = cruise_speed_mps  # the mission's horizontal speed (DO_CHANGE_SPEED)
        self.track: list[tuple[float, float, float, float]] = []  # (t, east, north, up) while flying
        self.events: list[str] = []  # "12.3 s: armed", ...
        self._pos, self._vel, self._heading_cdeg = [float(v) for v in pad_enu], (0.0, 0.0, 0.0), 0
        self._ground_z = float(pad_enu[2])  # the ground under the vehicle, above home
        self._launch = tuple(self._pos)  # where it last armed: RETURN_TO_LAUNCH's home
        self._running = self._complete = False  # running: a mission was started and is not complete
        self._item: MissionItem | None = None  # the item ``_legs`` were made for
        self._legs: list[tuple[float, float, float]] = []
        self._boot_s: float | None = None
        self._next_hb_s = self._next_pos_s = self._next_home_s = math.inf
        self._stepping, self._step0_s, self._steps = False, 0.0, 0  # steps at _step0_s + k * dt while flying
        self._last_current: tuple | None = None

    @property
    def position_enu(self) -> tuple[float, float, float]:
        return tuple(self._pos)

    @property
    def in_auto(self) -> bool:
        return self.mode == AUTO_MODE[self.firmware]

    @property
    def airborne(self) -> bool:
        return self._pos[2] > self._ground_z + ON_GROUND_M

    @property
    def flying(self) -> bool:
        """Armed and either off the ground or running a mission in AUTO (about to take off)."""
        return self.armed and (self.airborne or (self._running and self.in_auto))

    @property
    def mission_state(self) -> int:
        """MISSION_CURRENT.mission_state: NO_MISSION 1, NOT_STARTED 2, ACTIVE 3, PAUSED 4, COMPLETE 5."""
        if not self._has_mission():
            return NO_MISSION
        if self._running:
            return ACTIVE if self.in_auto else PAUSED
        return COMPLETE if self._complete else NOT_STARTED

    @property
    def deadline_s(self) -> float | None:
        server = self.server.deadline_s
        return None if self._boot_s is None else min(self._next_hb_s, self._next_pos_s, self._next_home_s,
                                                      math.inf if server is None else server,
                                                      self._next_step_s if self._stepping else math.inf)

    def start(self, now_s: float) -> list[Message]:
        if self._boot_s is not None:
            return []
        self._boot_s = now_s
        self._next_hb_s, self._next_pos_s = now_s + HEARTBEAT_PERIOD_S, now_s + POSITION_PERIOD_S[False]
        self._next_home_s = now_s if self.firmware in HOME_PERIOD_S else math.inf  # home is set: send it
        return self._out([self.heartbeat(), self._current_message(), self._position_message(now_s)])

    def receive(self, message: Message, now_s: float) -> list[Message]:
        a = message.addr
        if self._boot_s is None or a.target_system not in (0, self.system_id):
            return []
        out = self.server.receive(message, now_s)
        if isinstance(message, CommandLong) and (a.src_system, a.src_component) != self._own:
            out += self._on_command(message, now_s)
        return self._out(out)

    def poll(self, now_s: float) -> list[Message]:
        if self._boot_s is None:
            return []
        out = self.server.poll(now_s)
        while self._stepping and now_s >= self._next_step_s:
            t = self._next_step_s
            self._steps += 1
            out += self._step(t)
            self._stepping = self.flying
        if now_s >= self._next_hb_s:
            self._next_hb_s = _next(self._next_hb_s, HEARTBEAT_PERIOD_S, now_s)
            out += [self.heartbeat(), self._current_message()]
        if now_s >= self._next_pos_s:
            self._next_pos_s = _next(self._next_pos_s, POSITION_PERIOD_S[self.armed], now_s)
            out.append(self._position_message(now_s))
        if now_s >= self._next_home_s:
            self._next_home_s = _next(self._next_home_s, HOME_PERIOD_S[self.firmware], now_s)
            out.append(self.home_position())
        return self._out(out)

    def reboot(self, now_s: float) -> None:
        """A power cycle at ``now_s`` (see the module doc). Home stays: the mock has one, fixed."""
        self.server.power_cycle()
        if self._boot_s is None:
            return  # never switched on: nothing else to lose
        self._event(now_s, "power cycled" + (" in the air: fell to the ground" if self.airborne else ""))
        self.armed, self.mode, self.speed_mps = False, INITIAL_MODE[self.firmware], self.cruise_speed_mps
        self._pos[2], self._vel, self._item, self._legs = self._ground_z, (0.0, 0.0, 0.0), None, []
        self._running = self._complete = self._stepping = False
        self._last_current = None  # so the next answer carries a MISSION_CURRENT
        self._boot_s = now_s  # GLOBAL_POSITION_INT's time_boot_ms counts from 0 again
        self._next_hb_s, self._next_pos_s = now_s + HEARTBEAT_PERIOD_S, now_s + POSITION_PERIOD_S[False]
        self._next_home_s = now_s if self.firmware in HOME_PERIOD_S else math.inf

    @property
    def _own(self) -> tuple[int, int]:
        return (self.system_id, self.component_id)

    @property
    def _next_step_s(self) -> float:
        return self._step0_s + self._steps * PHYSICS_DT_S

    def heartbeat(self) -> Heartbeat:
        base = (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_AUTO_ENABLED if self.in_auto else 0)
                | (MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0))
        return Heartbeat(Address(*self._own), MAV_TYPE_QUADROTOR, self.firmware.mav_autopilot, base, self.mode,
                         MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY)

    def home_position(self) -> HomePosition:
        """HOME_POSITION of the mock's home (broadcast, as the autopilots send it)."""
        h = self.home
        return HomePosition(Address(*self._own), deg_to_e7(h.lat_deg), deg_to_e7(h.lon_deg), round(h.alt_amsl_m * 1000))

    def _current_message(self) -> MissionCurrent:
        return replace(self.server.current_message(), mission_state=self.mission_state,
                       mission_mode=1 if self.in_auto else 2)

    def _position_message(self, now_s: float) -> GlobalPositionInt:
        lat, lon, alt = self.frame.to_wgs84([self._pos])
        ve, vn, vu = self._vel
        return GlobalPositionInt(Address(*self._own), round((now_s - self._boot_s) * 1000),
                                 deg_to_e7(float(lat[0])), deg_to_e7(float(lon[0])), round(float(alt[0]) * 1000),
                                 round(self._pos[2] * 1000), _int16(vn * 100), _int16(ve * 100),
                                 _int16(-vu * 100), self._heading_cdeg)

    def _out(self, out: list[Message]) -> list[Message]:
        """The server's MISSION_CURRENTs with the flight's state; one more when the state changed.

        The count of stored items is not part of that state: an item-by-item upload changes it with
        every item, and a MISSION_CURRENT each time would double what the ground station decodes
        (the 1 Hz stream carries it, as on the autopilots)."""
        now = self._current_message()
        fixed = [replace(now, addr=msg.addr) if isinstance(msg, MissionCurrent) else msg for msg in out]
        key = (now.seq, now.mission_state, now.mission_mode)
        if key != self._last_current and not any(isinstance(msg, MissionCurrent) for msg in out):
            fixed.append(now)
        self._last_current = key
        return fixed

    def _event(self, now_s: float, text: str) -> None:
        self.events.append(f"{now_s:.1f} s: {text}")  # the server keeps its own ``server.events``

    def _on_command(self, m: CommandLong, now_s: float) -> list[Message]:
        p, c = m.params, m.command
        if c == MAV_CMD_COMPONENT_ARM_DISARM:  # param1 1 arm, 0 disarm
            ok = self._arm(now_s) if p[0] >= 0.5 else self._disarm(now_s, force=p[1] == FORCE_DISARM_MAGIC)
        elif c == MAV_CMD_DO_SET_MODE:
            ok = self._set_mode(p, now_s)
        elif c == MAV_CMD_MISSION_START:
            ok = self._has_mission()
            if ok:
                self._arm(now_s)
                self._change_mode(AUTO_MODE[self.firmware], now_s, start=False)
                first = int(p[0]) if math.isfinite(p[0]) and 0 < p[0] < len(self._mission()) else None
                self._start_mission(now_s, first)
        elif c == MAV_CMD_REQUEST_MESSAGE:
            to = Address(*self._own, m.addr.src_system, m.addr.src_component)
            if not (math.isfinite(p[0]) and int(p[0]) == MAVLINK_MSG_ID_HOME_POSITION):
                return [CommandAck(to, c, MAV_RESULT_UNSUPPORTED)]
            return [self.home_position(), CommandAck(to, c, MAV_RESULT_ACCEPTED)]  # ArduPilot's order
        else:
            return []
        to = Address(*self._own, m.addr.src_system, m.addr.src_component)
        return [CommandAck(to, c, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED)]

    def _arm(self, now_s: float) -> bool:
        if not self.armed:
            self.armed = True
            self._launch = tuple(self._pos)
            self._event(now_s, "armed")
            self._next_pos_s = min(self._next_pos_s, now_s + POSITION_PERIOD_S[True])
            if self.in_auto:
                self._start_mission(now_s)
        return True

    def _disarm(self, now_s: float, force: bool) -> bool:
        if self.airborne and not force:
            return False
        if self.armed:
            self._event(now_s, "disarmed in the air (forced): fell to the ground" if self.airborne else "disarmed")
            self.armed, self._running, self._item = False, False, None  # re-arming in AUTO resumes
            self._pos[2], self._vel = self._ground_z, (0.0, 0.0, 0.0)
        return True

    def _set_mode(self, p, now_s: float) -> bool:
        if not (math.isfinite(p[0]) and math.isfinite(p[1]) and int(p[0]) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return False
        mode = int(p[1])
        if self.firmware is Firmware.PX4 and mode < 256:
            mode = (mode << 16) | ((int(p[2]) if math.isfinite(p[2]) else 0) << 24)
        self._change_mode(mode, now_s, start=True)
        return True

    def _change_mode(self, mode: int, now_s: float, *, start: bool) -> None:
        if mode != self.mode:
            self.mode = mode
            self._event(now_s, f"mode {'AUTO' if self.in_auto else mode}")
        if start and self.in_auto and self.armed and not self._running:
            self._start_mission(now_s)
        if self.flying:
            self._start_stepping(now_s)

    def _mission(self) -> tuple[MissionItem, ...]:
        return self.server.lists["mission"]

    def _has_mission(self) -> bool:
        return len(self._mission()) > (1 if self.firmware is Firmware.ARDUPILOT else 0)

    def _start_mission(self, now_s: float, first: int | None = None) -> None:
        if not self._has_mission() or (self._running and first is None):
            return
        if first is None:
            first = 0 if self._complete else self.server.current
        if self.firmware is Firmware.ARDUPILOT:
            first = max(1, first)  # seq 0 is home
        self.server.current = first
        self._running, self._complete, self._item, self.speed_mps = True, False, None, self.cruise_speed_mps
        self._event(now_s, f"mission started at item {first}")
        self._start_stepping(now_s)

    def _start_stepping(self, now_s: float) -> None:
        if not self._stepping and self.flying:
            self._stepping, self._step0_s, self._steps = True, now_s, 1
            self.track.append((now_s, *self._pos))

    def _end_mission(self, now_s: float) -> None:
        self._running, self._complete, self._item, self._legs = False, True, None, []
        self._event(now_s, "mission complete")

    def _step(self, t: float) -> list[Message]:
        """Advance the flight by one physics step ending at ``t``."""
        self._vel = (0.0, 0.0, 0.0)
        budget, out = PHYSICS_DT_S, []
        for _ in range(len(self._mission()) + 2):  # items may take no time: at most one pass per step
            if budget <= 1e-12 or not (self._running and self.in_auto and self.armed):
                break
            items, seq = self._mission(), self.server.current
            if seq >= len(items):
                self._end_mission(t - budget)
                break
            if items[seq] is not self._item:
                self._begin(items[seq], seq)
            budget = self._fly_legs(budget)
            if budget < 0:  # under way, or loitering
                break
            out += self._item_done(seq, t - budget)
        self.track.append((t, *self._pos))  # steps run only while flying (this one may be the touchdown)
        ve, vn = self._vel[0], self._vel[1]
        if math.hypot(ve, vn) > 0.1:
            self._heading_cdeg = round(math.degrees(math.atan2(ve, vn)) * 100) % 36000
        return out

    def _begin(self, item: MissionItem, seq: int) -> None:
        """The legs that fly ``item`` from where the vehicle is now."""
        self._item = item
        if item.command == Cmd.DO_CHANGE_SPEED and math.isfinite(item.param2) and item.param2 > 0:
            self.speed_mps = float(item.param2)
        self._legs = item_legs(item, seq, self.firmware, tuple(self._pos), self.frame, self._ground_z, self._launch,
                               self.rtl_alt_m)

    def _fly_legs(self, budget: float) -> float:
        """Fly the item's legs for up to ``budget`` s: the time left once done, or -1 (under way, loitering)."""
        while self._legs:
            used, arrived = self._move_to(self._legs[0], budget)
            budget -= used
            if not arrived:
                return -1.0
            if len(self._legs) == 1 and self._item.command == Cmd.NAV_LOITER_UNLIM:
                return -1.0  # at the loiter point: hold
            self._legs.pop(0)
        return budget

    def _move_to(self, target: tuple[float, float, float], budget: float) -> tuple[float, bool]:
        d = [t - p for t, p in zip(target, self._pos)]
        h = math.hypot(d[0], d[1])
        need = max(h / self.speed_mps, max(d[2], 0.0) / self.climb_rate_mps, max(-d[2], 0.0) / self.descent_rate_mps)
        if need <= 1e-12:
            return 0.0, True
        self._vel = (d[0] / need, d[1] / need, d[2] / need)
        if need <= budget:
            self._pos = list(target)
            return need, True
        f = budget / need
        self._pos = [p + f * x for p, x in zip(self._pos, d)]
        return budget, False

    def _item_done(self, seq: int, at_s: float) -> list[Message]:
        command, out = self._item.command, []
        if command in NAV_REACHED and not (self.firmware is Firmware.ARDUPILOT and seq == 0):
            out.append(MissionItemReached(Address(*self._own), seq))
            self._event(at_s, f"reached mission item {seq}")
        self._item = None
        if command in (Cmd.NAV_LAND, Cmd.NAV_RETURN_TO_LAUNCH):
            self._ground_z, self._vel = self._pos[2], (0.0, 0.0, 0.0)
            self._event(at_s, "landed")
            self._end_mission(at_s)
            self._disarm(at_s, force=False)
        elif seq + 1 < len(self._mission()):
            self.server.current = seq + 1
        else:
            self._end_mission(at_s)
        return out
