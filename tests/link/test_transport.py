"""The link's real edges: connection strings, signing keys, pymavlink over loopback UDP, MAVSDK, the driver."""

import hashlib
import math
import time

import pytest

from uavpath_mission.errors import InputError, LinkError
from uavpath_mission.link import messages as m
from uavpath_mission.link.connections import parse_connection, to_mavsdk_url
from uavpath_mission.link.driver import run, start, wait_for_vehicle
from uavpath_mission.link.machine import Outcome
from uavpath_mission.link.pymavlink_transport import PymavlinkTransport
from uavpath_mission.link.signing import signing_key
from uavpath_mission.mission.items import MissionItem
from uavpath_mission.sim.ports import free_udp_port

GCS = m.Address(255, 190, 1, 1)
VEHICLE = m.Address(1, 1, 255, 190)
GCS_HEARTBEAT = m.Heartbeat(m.Address(255, 190), mav_type=6, autopilot=8)


# --- connection strings ---------------------------------------------------------------------------

@pytest.mark.parametrize("text, kind, host, port, url", [
    ("udpin:0.0.0.0:14550", "udpin", "0.0.0.0", 14550, "udpin:0.0.0.0:14550"),
    ("udp:127.0.0.1:14550", "udpin", "127.0.0.1", 14550, "udpin:127.0.0.1:14550"),
    ("udpout:10.0.0.2:14555", "udpout", "10.0.0.2", 14555, "udpout:10.0.0.2:14555"),
    ("tcp:localhost:5760", "tcp", "localhost", 5760, "tcp:localhost:5760"),
    ("tcpin:0.0.0.0:5760", "tcpin", "0.0.0.0", 5760, "tcpin:0.0.0.0:5760"),
    ("udp://:14540", "udpin", "0.0.0.0", 14540, "udpin:0.0.0.0:14540"),
    ("udp://192.168.1.5:14540", "udpin", "192.168.1.5", 14540, "udpin:192.168.1.5:14540"),
    ("udpin://0.0.0.0:14540", "udpin", "0.0.0.0", 14540, "udpin:0.0.0.0:14540"),
    ("udpout://127.0.0.1:14580", "udpout", "127.0.0.1", 14580, "udpout:127.0.0.1:14580"),
    ("tcp://127.0.0.1:5760", "tcp", "127.0.0.1", 5760, "tcp:127.0.0.1:5760"),
])
def test_network_connections_in_both_spellings(text, kind, host, port, url):
    c = parse_connection(text)
    assert (c.kind, c.host, c.port, c.url, c.device, c.baud) == (kind, host, port, url, None, None)
    back = parse_connection(to_mavsdk_url(c))
    assert (back.kind, back.host, back.port, back.url) == (c.kind, c.host, c.port, c.url)


@pytest.mark.parametrize("text, device, baud", [
    ("/dev/ttyUSB0", "/dev/ttyUSB0", 57600),
    ("/dev/ttyUSB0,115200", "/dev/ttyUSB0", 115200),
    ("/dev/ttyACM0:921600", "/dev/ttyACM0", 921600),
    ("/dev/serial/by-id/usb-ArduPilot_fmuv3-if00,57600", "/dev/serial/by-id/usb-ArduPilot_fmuv3-if00", 57600),
    ("COM3,57600", "COM3", 57600),
    ("serial:///dev/ttyUSB0", "/dev/ttyUSB0", 57600),
    ("serial:///dev/ttyUSB0:115200", "/dev/ttyUSB0", 115200),
])
def test_serial_connections(text, device, baud):
    c = parse_connection(text)
    assert (c.kind, c.device, c.baud, c.url, c.host, c.port) == ("serial", device, baud, device, None, None)
    assert to_mavsdk_url(c) == f"serial://{device}:{baud}"


def test_mavsdk_spelling_of_each_kind():
    assert to_mavsdk_url(parse_connection("udp:0.0.0.0:14550")) == "udpin://0.0.0.0:14550"
    assert to_mavsdk_url(parse_connection("udpout:127.0.0.1:14550")) == "udpout://127.0.0.1:14550"
    assert to_mavsdk_url(parse_connection("tcp:127.0.0.1:5760")) == "tcpout://127.0.0.1:5760"
    assert to_mavsdk_url(parse_connection("tcpin:0.0.0.0:5760")) == "tcpin://0.0.0.0:5760"


@pytest.mark.parametrize("text, problem", [
    ("", "empty"),
    ("bogus:1.2.3.4:5", "unknown scheme 'bogus'"),
    ("http://1.2.3.4:80", "unknown scheme 'http://'"),
    ("udpin:0.0.0.0:0", "port must be 1..65535"),
    ("udpin:0.0.0.0:65536", "port must be 1..65535"),
    ("udp://:abc", "port must be 1..65535"),
    ("udpout::14550", "missing host"),
    ("udpout://:14550", "missing host"),
    ("tcp://:5760", "missing host"),
    ("udpin:14550", "expected HOST:PORT"),
    ("udpout", "unknown scheme"),
    ("/dev/ttyUSB0,fast", "baud rate"),
    ("serial://", "missing serial device"),
])
def test_bad_connections_name_the_string_and_the_problem(text, problem):
    with pytest.raises(InputError) as e:
        parse_connection(text)
    assert problem in str(e.value)
    if text:
        assert repr(text) in str(e.value)


# --- signing keys ---------------------------------------------------------------------------------

def test_signing_key_hex_or_passphrase():
    hexkey = "00112233445566778899aabbccddeeff" * 2
    assert signing_key(hexkey) == bytes.fromhex(hexkey)
    assert signing_key(hexkey.upper()) == bytes.fromhex(hexkey)
    assert signing_key("correct horse") == hashlib.sha256(b"correct horse").digest()
    assert signing_key(hexkey[:-1]) == hashlib.sha256(hexkey[:-1].encode()).digest()  # 63 digits: a passphrase
    assert signing_key("pässwort") == hashlib.sha256("pässwort".encode()).digest()
    assert all(len(signing_key(t)) == 32 for t in ("x", hexkey))
    with pytest.raises(InputError):
        signing_key("")


# --- pymavlink over loopback UDP -------------------------------------------------------------------

@pytest.fixture
def pair(request):
    """(vehicle side listening on udpin, GCS side on udpout), the GCS already known to the listener."""
    keys = getattr(request, "param", (None, None))
    port = free_udp_port()
    vehicle = PymavlinkTransport.open(parse_connection(f"udpin:127.0.0.1:{port}"), signing_key=keys[0],
                                      system_id=1, component_id=1)
    gcs = PymavlinkTransport.open(parse_connection(f"udpout:127.0.0.1:{port}"), signing_key=keys[1])
    yield vehicle, gcs
    gcs.close()
    vehicle.close()


def recv_next(t, timeout_s=2.0):
    return t.recv(timeout_s)


ITEMS = [
    MissionItem(seq=0, frame=0, command=16, param4=math.nan, x=473977418, y=85455938, z=488.5, current=1),
    MissionItem(seq=7, frame=3, command=22, param1=15.0, param4=math.nan, x=-336283410, y=-1795234561,
                z=30.25, autocontinue=0),
    MissionItem(seq=2, frame=2, command=178, param1=1.0, param2=12.5, param3=-1.0),
    MissionItem(seq=3, frame=5, command=5001, param1=4.0, x=900000000, y=1800000000, mission_type=1),
    MissionItem(seq=1, frame=6, command=5100, x=-900000000, y=-1800000000, z=-2.0, mission_type=2),
]


def equal(a, b) -> bool:
    """Field equality where NaN equals NaN (dataclass == would say NaN != NaN)."""
    if type(a) is not type(b):
        return False
    for name in a.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if hasattr(x, "__dataclass_fields__"):
            if not equal(x, y):
                return False
        elif isinstance(x, float) and math.isnan(x):
            if not (isinstance(y, float) and math.isnan(y)):
                return False
        elif x != y:
            return False
    return True


def vehicle_to_gcs_messages():
    a = VEHICLE
    b = m.Address(1, 1)  # broadcasts carry no target
    return [
        m.Heartbeat(b, mav_type=2, autopilot=3, base_mode=89, custom_mode=4, system_status=4),
        m.MissionCount(a, count=12, mission_type=1),
        m.MissionRequestInt(a, seq=5, mission_type=2),
        m.MissionRequest(a, seq=3),
        m.MissionAck(a, result=m.MissionResult.INVALID_PARAM5_X, mission_type=1),
        m.MissionCurrent(b, seq=4, total=9, mission_state=3, mission_mode=1),
        m.MissionItemReached(b, seq=6),
        m.CommandAck(a, command=224, result=0),
        m.StatusText(b, severity=6, text="Mission upload timeout"),
        m.StatusText(b, severity=3, text="x" * 50),
        m.GlobalPositionInt(b, time_boot_ms=123_456, lat=-353632610, lon=1491652300, alt_mm=614_250,
                            relative_alt_mm=30_250, vx=-250, vy=1000, vz=-300, hdg=35_999),
        m.GlobalPositionInt(b, time_boot_ms=0, lat=900000000, lon=-1800000000, alt_mm=-2_000,
                            relative_alt_mm=0, vx=0, vy=0, vz=0, hdg=65535),
        m.HomePosition(b, lat_e7=-353632610, lon_e7=1491652300, alt_mm=584_000),
        m.HomePosition(b, lat_e7=-900000000, lon_e7=1800000000, alt_mm=-400_123),
        m.CommandAck(a, command=512, result=3),
    ] + [m.MissionItemInt(a, item) for item in ITEMS]


def gcs_to_vehicle_messages():
    a = GCS
    return [
        m.Heartbeat(m.Address(255, 190), mav_type=6, autopilot=8),
        m.MissionCount(a, count=3, mission_type=2),
        m.MissionRequestList(a, mission_type=1),
        m.MissionClearAll(a, mission_type=255),
        m.MissionSetCurrent(a, seq=4),
        m.MissionAck(a, result=0, mission_type=2),
        m.MissionRequestInt(a, seq=1),
        m.CommandLong(a, command=224, params=(3.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0), confirmation=2),
        m.CommandLong(a, command=400, params=(1.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
        m.CommandLong(a, command=176, params=(1.0, 4.0, 4.0, 0.0, 0.0, 0.0, 0.0)),
        m.CommandLong(a, command=512, params=(242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), confirmation=1),
    ] + [m.MissionItemInt(a, item) for item in ITEMS]


def test_every_message_survives_the_wire_both_ways(pair):
    vehicle, gcs = pair
    for msg in gcs_to_vehicle_messages():  # GCS first: the listener learns where to answer
        gcs.send(msg)
        got = recv_next(vehicle)
        assert equal(got, msg), (msg, got)
    for msg in vehicle_to_gcs_messages():
        vehicle.send(msg)
        got = recv_next(gcs)
        assert equal(got, msg), (msg, got)
    assert gcs.recv(0.05) is None and gcs.rejected_unsigned == vehicle.rejected_unsigned == 0


def test_nan_and_extremes_are_exact_on_the_item(pair):
    vehicle, gcs = pair
    gcs.send(m.MissionItemInt(GCS, ITEMS[1]))
    got = recv_next(vehicle).item
    assert math.isnan(got.param4) and (got.x, got.y, got.z, got.mission_type) == (-336283410, -1795234561, 30.25, 0)
    assert isinstance(got.x, int) and isinstance(got.y, int)


def test_other_messages_are_skipped(pair):
    vehicle, gcs = pair
    gcs._conn.mav.param_request_list_send(1, 1)  # not a mission-protocol message
    gcs.send(m.MissionCount(GCS, count=1))
    assert equal(recv_next(vehicle), m.MissionCount(GCS, count=1))
    assert vehicle.recv(0.05) is None


KEY = signing_key("uavpath test")


@pytest.mark.parametrize("pair", [(KEY, KEY)], indirect=True)
def test_signed_both_ways(pair):
    vehicle, gcs = pair
    gcs.send(m.MissionRequestList(GCS))
    assert equal(recv_next(vehicle), m.MissionRequestList(GCS))
    vehicle.send(m.MissionCount(VEHICLE, count=2))
    assert equal(recv_next(gcs), m.MissionCount(VEHICLE, count=2))
    assert vehicle.rejected_unsigned == gcs.rejected_unsigned == 0


@pytest.mark.parametrize("pair", [(KEY, None), (KEY, signing_key("another key"))], indirect=True,
                         ids=["unsigned", "wrong-key"])
def test_signed_receiver_rejects_unsigned_and_wrongly_signed(pair):
    vehicle, gcs = pair
    for i in range(3):
        gcs.send(m.MissionCount(GCS, count=i))
    assert vehicle.recv(0.3) is None
    assert vehicle.rejected_unsigned == 3


def test_open_errors_name_the_connection():
    with pytest.raises(LinkError, match="cannot open connection '/dev/no-such-tty,57600'"):
        PymavlinkTransport.open(parse_connection("/dev/no-such-tty,57600"), signing_key=None)
    with pytest.raises(LinkError, match="cannot open connection 'udpin:192.0.2.1:14550'"):  # not our address
        PymavlinkTransport.open(parse_connection("udpin:192.0.2.1:14550"), signing_key=None)


# --- MAVSDK as the vehicle ------------------------------------------------------------------------

def test_wait_for_vehicle_sees_a_mavsdk_autopilot():
    from mavsdk import ComponentType, Configuration, Mavsdk

    port = free_udp_port()
    ours = PymavlinkTransport.open(parse_connection(f"udpin:127.0.0.1:{port}"), signing_key=None)
    ap = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    try:
        ap.add_any_connection(f"udpout://127.0.0.1:{port}")
        hb = wait_for_vehicle(ours, timeout_s=5.0, heartbeat=GCS_HEARTBEAT)
    finally:
        ap.destroy()
        ours.close()
    # MAVSDK's AUTOPILOT configuration says MAV_TYPE_GENERIC (0) and MAV_AUTOPILOT_GENERIC (0), from 1/1.
    assert (hb.mav_type, hb.autopilot) == (0, m.Autopilot.GENERIC)
    assert (hb.addr.src_system, hb.addr.src_component) == (1, 1)


def test_wait_for_vehicle_gives_up_naming_the_link():
    port = free_udp_port()
    ours = PymavlinkTransport.open(parse_connection(f"udpin:127.0.0.1:{port}"), signing_key=None)
    try:
        with pytest.raises(LinkError, match=f"no heartbeat from a vehicle on udpin:127.0.0.1:{port} within 0.3 s"):
            wait_for_vehicle(ours, timeout_s=0.3, heartbeat=GCS_HEARTBEAT)
    finally:
        ours.close()


# --- the driver, on fake time ---------------------------------------------------------------------

class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


class FakeTransport:
    """Receives from a schedule of (time, message); recv advances the fake clock."""

    def __init__(self, clock, schedule=()):
        self.clock, self.schedule, self.sent = clock, list(schedule), []

    def send(self, msg):
        self.sent.append((self.clock.t, msg))

    def recv(self, timeout_s):
        assert 0.0 <= timeout_s <= 0.1 + 1e-9
        if self.schedule and self.schedule[0][0] <= self.clock.t + timeout_s:
            at, msg = self.schedule.pop(0)
            self.clock.t = max(self.clock.t, at)
            return msg
        self.clock.t += timeout_s
        return None


class Pinger:
    """Sends a request at start and again at each 0.5 s deadline; done when an ACK arrives."""

    def __init__(self, give_up_after=None):
        self.done, self.outcome, self.deadline_s = False, None, None
        self.polls, self.give_up_after = [], give_up_after

    def start(self, now_s):
        self.deadline_s = now_s + 0.5
        return [m.MissionRequestList(GCS)]

    def receive(self, message, now_s):
        if isinstance(message, m.MissionAck):
            self.done, self.outcome, self.deadline_s = True, Outcome(ok=True, message="acked"), None
        return []

    def poll(self, now_s):
        self.polls.append(now_s)
        self.deadline_s = now_s + 0.5
        return [m.MissionRequestList(GCS)]


def test_driver_polls_at_the_deadline_and_ends_on_done():
    clock = FakeClock()
    t = FakeTransport(clock, [(101.2, m.MissionCurrent(VEHICLE, seq=0)), (101.7, m.MissionAck(VEHICLE, 0))])
    machine = Pinger()
    progress = []
    out = run(machine, t, clock=clock, deadline_s=10.0, heartbeat=GCS_HEARTBEAT, on_progress=progress.append)
    assert out == Outcome(ok=True, message="acked")
    assert machine.polls == pytest.approx([100.5, 101.0, 101.5])
    requests = [at for at, msg in t.sent if isinstance(msg, m.MissionRequestList)]
    heartbeats = [at for at, msg in t.sent if isinstance(msg, m.Heartbeat)]
    assert requests == pytest.approx([100.0, 100.5, 101.0, 101.5])
    assert heartbeats == pytest.approx([100.0, 101.0])
    assert len(progress) == 5  # three polls, two receives


def test_driver_gives_up_at_the_overall_deadline():
    clock = FakeClock()
    t = FakeTransport(clock)
    machine = Pinger()
    out = run(machine, t, clock=clock, deadline_s=2.0, heartbeat=None)
    assert not out.ok and out.message.startswith("gave up after 2.0 s")
    assert len(machine.polls) == 3 and clock.t == pytest.approx(102.0)
    assert not any(isinstance(msg, m.Heartbeat) for _, msg in t.sent)


def test_driver_reads_a_deadline_that_grows_with_the_transfer():
    """A download learns its length from MISSION_COUNT: the budget is read again as it goes, so a
    long list over a slow link is not cut off at the budget of an empty one."""
    clock = FakeClock()
    machine = Pinger()
    out = run(machine, FakeTransport(clock), clock=clock, deadline_s=lambda mc: min(3.0, 1.0 + len(mc.polls)),
              heartbeat=None)
    assert not out.ok and clock.t == pytest.approx(103.0)  # a budget read once would have ended at 101.0


class Listener:
    """Sends a COMMAND_LONG at start and every 0.3 s; done on a HOME_POSITION; records what it heard."""

    def __init__(self):
        self.done, self.outcome, self.deadline_s, self.heard, self.polls = False, None, None, [], []

    def _ask(self, now_s):
        self.deadline_s = now_s + 0.3
        return [m.CommandLong(GCS, command=512, params=(242.0,) + (0.0,) * 6)]

    def start(self, now_s):  # as the clients' start: a second call sends nothing
        return [] if self.deadline_s is not None else self._ask(now_s)

    def receive(self, message, now_s):
        self.heard.append((now_s, message))
        if isinstance(message, m.HomePosition):
            self.done, self.outcome, self.deadline_s = True, Outcome(ok=True, message="home"), None
        return []

    def poll(self, now_s):
        self.polls.append(now_s)
        return self._ask(now_s)


def test_driver_runs_machines_beside_the_one_it_drives():
    """A machine beside (the home request during a download) hears everything and is polled at its
    deadlines, but does not end the run; run again on its own, it goes on where it was."""
    clock = FakeClock()
    home = m.HomePosition(VEHICLE, 1, 2, 3)
    t = FakeTransport(clock, [(100.4, m.MissionCurrent(VEHICLE, seq=0)), (101.7, m.MissionAck(VEHICLE, 0)),
                              (102.05, home)])
    main, side = Pinger(), Listener()
    start(side, t, clock=clock)
    out = run(main, t, clock=clock, deadline_s=10.0, heartbeat=None, beside=[side])
    assert out.ok and not side.done and clock.t == pytest.approx(101.7)
    assert side.polls == pytest.approx([100.3, 100.6, 100.9, 101.2, 101.5])
    assert [type(msg) for _, msg in side.heard] == [m.MissionCurrent, m.MissionAck]  # every message, main's too
    assert len([msg for _, msg in t.sent if isinstance(msg, m.CommandLong)]) == 1 + 5
    out = run(side, t, clock=clock, deadline_s=10.0, heartbeat=None)  # start again: nothing new sent
    assert out.ok and side.polls[-1] == pytest.approx(101.8) and clock.t == pytest.approx(102.05)
    assert len([msg for _, msg in t.sent if isinstance(msg, m.CommandLong)]) == 1 + 6


def test_the_download_budget_counts_the_items_the_vehicle_announced():
    from uavpath_mission.link.client import DownloadClient
    from uavpath_mission.link.machine import Timing
    from uavpath_mission.link.operations import transfer_budget_s

    timing = Timing()
    client = DownloadClient(own_system=255, own_component=190, target_system=1, target_component=1,
                            mission_type=0, timing=timing)
    before = transfer_budget_s(client, timing)
    client.start(0.0)
    client.receive(m.MissionCount(m.Address(1, 1, 255, 190), 1000, 0), 0.1)
    per_item_s = (timing.retries + 1) * max(timing.timeout_s, timing.item_timeout_s)
    assert transfer_budget_s(client, timing) == pytest.approx(before + 1000 * per_item_s)


def test_driver_on_a_real_link(pair):
    vehicle, gcs = pair
    machine = Pinger()
    gcs.send(GCS_HEARTBEAT)
    assert isinstance(recv_next(vehicle), m.Heartbeat)
    vehicle.send(m.MissionAck(VEHICLE, 0))
    t0 = time.monotonic()
    assert run(machine, gcs, deadline_s=3.0, heartbeat=GCS_HEARTBEAT).ok
    assert time.monotonic() - t0 < 1.0
