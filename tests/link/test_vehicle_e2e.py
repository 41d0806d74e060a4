"""The CLI's pymavlink link end to end: real sockets on 127.0.0.1, real vehicles.

The vehicle is MAVSDK 4.1.0's ``MissionRawServer`` (an AUTOPILOT ``Mavsdk`` sending to us with
``udpout://``, while we listen with ``udpin:``) or, for signing and refusals, the scripted
``FakeVehicle`` on a real ``PymavlinkTransport``. Lossy links go through ``LossyUdpProxy``.
MAVSDK's heartbeat names a GENERIC autopilot, so the flavour comes from the file or ``--firmware``.

Runs that must wait out a timeout (no vehicle heard for 5 s, a 70 % loss link) and the lossy
uploads are started together in background threads by module fixtures, so their waits overlap.
"""

from __future__ import annotations

import io
import json
import socket
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pytest

pytest.importorskip("mavsdk")

from fake_vehicle import AUTOPILOT_ARDUPILOT, AUTOPILOT_PX4, FakeVehicle, run_vehicle_over_udp
from interop import FIXTURES
from lossy_udp import DOWN, UP, LossyUdpProxy

from uavpath_mission.cli.main import main
from uavpath_mission.cli.show_cmd import read_mission_file
from uavpath_mission.link.messages import MissionResult
from uavpath_mission.link.signing import signing_key
from uavpath_mission.mission import qgc_plan
from uavpath_mission.mission.convert import for_firmware
from uavpath_mission.mission.items import Firmware, MissionItem
from uavpath_mission.sim.ports import free_udp_port

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
SCENARIOS = sorted(MISSIONS.glob("*.toml"))
VALID_FIXTURES = ["qgc/simple_square.plan", "mavsdk/qgroundcontrol_sample.plan",
                  "mavsdk/qgroundcontrol_sample_with_digicam_control.plan",
                  "mavsdk/qgroundcontrol_sample_with_survey.plan", "qgc/MissionPlanner.waypoints",
                  "mavsdk/mission_planner_sample.txt"]
LIST_OF_TYPE = {0: "mission", 1: "fence", 2: "rally"}
PASSPHRASE = "correct horse battery staple"
HEX_KEY = "00112233445566778899aabbccddeeff" * 2
FAST_FAIL = ["--timeout", "0.3", "--retries", "3"]


@dataclass
class Run:
    code: int
    out: str
    err: str
    seconds: float

    @property
    def summary(self) -> dict:
        return json.loads(self.out)

    def error_line(self) -> str:
        lines = self.err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), f"not one error line: {self.err!r}"
        return lines[0]


def cli(*argv) -> Run:
    out, err = io.StringIO(), io.StringIO()
    started = time.monotonic()
    code = main([str(a) for a in argv], stdout=out, stderr=err)
    return Run(code, out.getvalue(), err.getvalue(), time.monotonic() - started)


class MavsdkVehicle:
    """MAVSDK as the autopilot (system 1, GENERIC), sending to ``udpout://127.0.0.1:PORT``;
    records every list its MissionRawServer receives as (result name, items)."""

    def __init__(self, port: int):
        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.mission_raw_server import MissionRawServer

        self.received: list[tuple[str, tuple[MissionItem, ...]]] = []
        self._lock = threading.Lock()
        self.ap = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
        self.server = None
        try:
            self.ap.add_any_connection(f"udpout://127.0.0.1:{port}")
            self.server = MissionRawServer(self.ap.server_component(0))
            self.server.subscribe_incoming_mission(self._incoming)
        except BaseException:
            self.close()
            raise

    def _incoming(self, result, plan, _user_data):
        from uavpath_mission.link.mavsdk_link import from_mavsdk

        with self._lock:
            self.received.append((result.name, tuple(from_mavsdk(i) for i in plan.mission_items)))

    def snapshot(self) -> list[tuple[str, tuple[MissionItem, ...]]]:
        with self._lock:
            return list(self.received)

    def holds(self, name: str, since: int = 0, wait_s: float = 10.0) -> tuple[MissionItem, ...] | None:
        """The last list of type ``name`` the server accepted (after the first ``since`` callbacks).

        MAVSDK calls the incoming-mission callback from its own thread after it has acknowledged
        the list, so on a busy machine the callback can come after our upload has returned:
        wait up to ``wait_s`` for one.
        """
        deadline = time.monotonic() + wait_s
        while True:
            last = None
            for result, items in self.snapshot()[since:]:
                if result == "SUCCESS" and items and LIST_OF_TYPE[items[0].mission_type] == name:
                    last = items
            if last is not None or time.monotonic() >= deadline:
                return last
            time.sleep(0.02)

    def close(self) -> None:
        if self.server is not None:
            self.server.destroy()
            self.server = None
        self.ap.destroy()


def sent_lists(path: Path, firmware: Firmware) -> dict[str, tuple[MissionItem, ...]]:
    """What ``upload`` sends for ``path`` to a vehicle of ``firmware``: the non-empty lists."""
    plan = for_firmware(read_mission_file(path, firmware), firmware)
    return {n: tuple(getattr(plan, n)) for n in ("mission", "fence", "rally") if getattr(plan, n)}


def same(a, b) -> bool:
    return a is not None and len(a) == len(b) and all(x.same_as(y) for x, y in zip(a, b))


# -- fixtures ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def vehicle():
    """One MAVSDK vehicle for the clean-link tests; we listen on ``vehicle.conn``."""
    port = free_udp_port()
    v = MavsdkVehicle(port)
    v.conn = f"udpin:127.0.0.1:{port}"
    try:
        yield v
    finally:
        v.close()


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """Every scenario planned and exported (.plan) once: ArduPilot flavour, and PX4 with a fence where one fits."""
    out = tmp_path_factory.mktemp("exports")
    files = {}
    for scenario in SCENARIOS:
        for firmware in ("ardupilot", "px4"):
            d = out / firmware
            args = ["plan", scenario, "--iterations", 30, "--out", d, "--firmware", firmware]
            run = cli(*args, "--fence") if firmware == "px4" else cli(*args)
            if run.code != 0:  # a fence that the path would breach: export without it
                run = cli(*args)
            assert run.code == 0, run.err
            files[(scenario.stem, firmware)] = d / f"{scenario.stem}.plan"
    return files


@dataclass
class LossyResult:
    run: Run
    file: Path
    firmware: Firmware
    received: list
    conn: str
    counters: dict = field(default_factory=dict)


def _lossy_upload(file: Path, firmware: Firmware, loss: float, seed: int, extra: tuple = ()) -> LossyResult:
    """One upload through its own lossy proxy to its own MAVSDK vehicle."""
    listen = free_udp_port()
    with LossyUdpProxy(listen, loss=loss, duplicate=0.1, jitter_ms=30, seed=seed) as proxy:
        v = MavsdkVehicle(proxy.port)
        try:
            conn = f"udpin:127.0.0.1:{listen}"
            run = cli("upload", file, "--connect", conn, "--json", *extra)
            time.sleep(0.2)  # a last callback still on its way
            return LossyResult(run, file, firmware, v.snapshot(), conn, {d: proxy.counters[d] for d in (UP, DOWN)})
        finally:
            v.close()


SLOW_LINK = ("--timeout", "3")
LOSSY_20 = [("fig08_circles_2d", "ardupilot", 1), ("fig09_apf_2d", "px4", 2), ("fig10_apf_trap_2d", "ardupilot", 3),
            ("fig11_spheres_3d", "px4", 4), ("fig12_terrain_3d", "ardupilot", 5)]
LOSSY_70 = [("fig08_circles_2d", "ardupilot", 11), ("fig09_apf_2d", "px4", 12), ("fig12_terrain_3d", "px4", 13)]


@pytest.fixture(scope="module")
def lossy_runs(exports):
    """All lossy uploads at once, each on its own proxy and vehicle: {(loss, scenario, firmware, seed): future}."""
    cases = [(0.2, *c) for c in LOSSY_20] + [(0.7, *c) for c in LOSSY_70]
    with ThreadPoolExecutor(max_workers=len(cases)) as pool:
        # A lossy radio link gets the slow-link settings the CLI offers (--timeout 3: item re-requests
        # every 0.5 s), so scheduling delays of 8 vehicles on 2 cores are not mistaken for loss.
        futures = {(loss, name, fw, seed): pool.submit(_lossy_upload, exports[(name, fw)], Firmware(fw), loss, seed,
                                                       FAST_FAIL if loss > 0.5 else SLOW_LINK)
                   for loss, name, fw, seed in cases}
        yield futures


# -- the lossy proxy itself ---------------------------------------------------------------------

def test_lossy_proxy_rates_both_ways():
    """2000 datagrams to an echo server: about 20 % lost and 10 % of the rest doubled each way."""
    n, loss, dup = 2000, 0.2, 0.1
    echo = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    echo.bind(("127.0.0.1", 0))
    client.bind(("127.0.0.1", 0))
    for s in (echo, client):
        s.settimeout(0.1)
    echoed, got = [], []
    stop = threading.Event()

    def serve(sock, sink, reply):
        # Until told to stop, not until a pause: a starved thread on a loaded machine can see a
        # pause of a second and would stop counting early.
        while not stop.is_set():
            try:
                data, addr = sock.recvfrom(64)
            except TimeoutError:
                continue
            except OSError:
                return
            sink.append(data)
            if reply:
                sock.sendto(data, addr)

    threads = [threading.Thread(target=serve, args=(echo, echoed, True)),
               threading.Thread(target=serve, args=(client, got, False))]
    try:
        with LossyUdpProxy(echo.getsockname()[1], loss=loss, duplicate=dup, jitter_ms=5, seed=7) as proxy:
            up, down = proxy.counters[UP], proxy.counters[DOWN]

            def settled(sent: int) -> bool:
                queues_empty = all(c.forwarded == c.received - c.dropped + c.duplicated for c in (up, down))
                return (queues_empty and up.received == sent and len(echoed) == up.forwarded
                        and down.received == len(echoed) and len(got) == down.forwarded)

            def wait_until_settled(sent: int) -> None:
                deadline = time.monotonic() + 10.0
                while time.monotonic() < deadline and not settled(sent):
                    time.sleep(0.002)

            for t in threads:
                t.start()
            for i in range(n):
                client.sendto(i.to_bytes(4, "big"), ("127.0.0.1", proxy.port))
                if i % 100 == 99:
                    # Every copy delivered both ways before the next hundred: the socket buffers
                    # cannot overflow, however slowly a loaded machine runs the proxy.
                    wait_until_settled(i + 1)
            wait_until_settled(n)
            stop.set()
            for t in threads:
                t.join(timeout=10.0)
    finally:
        echo.close()
        client.close()
    for c, sent in ((up, n), (down, len(echoed))):
        assert c.received == sent
        assert abs(c.dropped - loss * sent) < 5 * (sent * loss * (1 - loss)) ** 0.5
        kept = sent - c.dropped
        assert abs(c.duplicated - dup * kept) < 5 * (kept * dup * (1 - dup)) ** 0.5
        assert c.forwarded == kept + c.duplicated
    assert len(echoed) == up.forwarded and len(got) == down.forwarded
    order = [int.from_bytes(d, "big") for d in echoed]
    assert order != sorted(order), "a 5 ms jitter should have reordered something"


# -- every shipped scenario and every valid fixture, clean link ----------------------------------

@pytest.mark.parametrize("scenario", SCENARIOS, ids=[s.stem for s in SCENARIOS])
def test_every_scenario_plans_uploads_and_verifies(vehicle, scenario):
    firmware = "px4" if SCENARIOS.index(scenario) % 2 else "ardupilot"
    before = len(vehicle.snapshot())
    run = cli("plan", scenario, "--iterations", 30, "--upload", vehicle.conn, "--firmware", firmware, "--json")
    assert run.code == 0, run.err
    summary = run.summary
    upload = summary["upload"]
    assert upload["firmware"] == firmware and upload["vehicle"] == {"system_id": 1, "autopilot": 0}
    assert upload["verified"] == {"mission": summary["mission"]["items"]}
    held = vehicle.holds("mission", before)
    assert held is not None and len(held) == summary["mission"]["items"]


@pytest.mark.parametrize("name", VALID_FIXTURES)
def test_every_valid_fixture_uploads_and_verifies(vehicle, name):
    path = FIXTURES / name
    firmware = ["--firmware", "px4"] if path.suffix != ".plan" else []
    before = len(vehicle.snapshot())
    run = cli("upload", path, "--connect", vehicle.conn, "--json", *firmware)
    assert run.code == 0, run.err
    flavour = Firmware(run.summary["firmware"])
    sent = sent_lists(path, flavour)
    assert run.summary["verified"] == {n: len(v) for n, v in sent.items()}
    for list_name, items in sent.items():
        assert same(vehicle.holds(list_name, before), items), list_name


def test_download_and_clear(vehicle, tmp_path):
    path = FIXTURES / "mavsdk/qgroundcontrol_sample_with_survey.plan"
    assert cli("upload", path, "--connect", vehicle.conn).code == 0
    sent = sent_lists(path, Firmware.PX4)["mission"]

    target = tmp_path / "back.plan"
    run = cli("download", "--connect", vehicle.conn, "-o", target, "--firmware", "px4", "--json")
    assert run.code == 0, run.err
    assert run.summary["items"] == {"mission": len(sent), "fence": 0, "rally": 0}
    back = qgc_plan.load(target)
    assert same(back.mission, sent)
    # MAVSDK's server never answers the home request: home stays unknown, and at the defaults that
    # silence costs at most what is left of the request's 1.5 s beside the transfers (it was a 9 s
    # wait after them), on top of up to 1 s for the first heartbeat
    assert not back.home_known and run.seconds < 6.0, run.seconds

    run = cli("clear", "--connect", vehicle.conn, "--firmware", "px4", "--json")
    assert run.code == 0, run.err
    assert run.summary == {"connection": vehicle.conn, "cleared": True, "firmware": "px4"}  # --firmware: its word
    run = cli("download", "--connect", vehicle.conn, "-o", tmp_path / "empty.plan", "--firmware", "px4", "--json")
    assert run.code == 0, run.err
    assert run.summary["items"] == {"mission": 0, "fence": 0, "rally": 0}
    assert qgc_plan.load(tmp_path / "empty.plan").mission == ()


# -- lossy links ----------------------------------------------------------------------------------

def _check_never_lies(r: LossyResult) -> None:
    """Exit 0 only if the vehicle holds every list as sent; otherwise exit 1 and one line."""
    if r.run.code == 0:
        sent = sent_lists(r.file, r.firmware)
        assert r.run.summary["verified"] == {n: len(v) for n, v in sent.items()}
        last = {}
        for result, items in r.received:
            if result == "SUCCESS" and items:
                last[LIST_OF_TYPE[items[0].mission_type]] = items
        for name, items in sent.items():
            assert same(last.get(name), items), f"exit 0 but the vehicle does not hold the {name} list"
    else:
        assert r.run.code == 1, r.run.err
        r.run.error_line()


@pytest.mark.parametrize("case", LOSSY_20, ids=[f"{n}-{fw}-seed{s}" for n, fw, s in LOSSY_20])
def test_20_percent_loss_uploads_verify(lossy_runs, case):
    r = lossy_runs[(0.2, *case)].result()
    _check_never_lies(r)
    up, down = r.counters[UP], r.counters[DOWN]
    assert up.dropped and down.dropped, "the proxy dropped nothing: the link was not lossy"
    assert r.run.code == 0, r.run.error_line()


@pytest.mark.parametrize("case", LOSSY_70, ids=[f"{n}-{fw}-seed{s}" for n, fw, s in LOSSY_70])
def test_70_percent_loss_fails_cleanly_and_never_lies(lossy_runs, case):
    r = lossy_runs[(0.7, *case)].result()
    _check_never_lies(r)
    assert r.run.seconds < 30.0
    assert r.run.code == 1, "70 % loss, yet verified (and the vehicle does hold it): an improbable seed"
    assert r.run.error_line().startswith(f"error: {r.conn}: "), r.run.err


# -- the scripted vehicle over UDP: signing, refusals ---------------------------------------------

def _fake(autopilot=AUTOPILOT_PX4, key=None, vehicle=None):
    port = free_udp_port()
    v = run_vehicle_over_udp(f"udpin:127.0.0.1:{port}", vehicle, autopilot=autopilot, signing_key=key)
    v.conn = f"udpout:127.0.0.1:{port}"
    return v


SQUARE = FIXTURES / "qgc/simple_square.plan"


@pytest.mark.parametrize("key", [PASSPHRASE, HEX_KEY], ids=["passphrase", "hex"])
@pytest.mark.parametrize("autopilot", [AUTOPILOT_ARDUPILOT, AUTOPILOT_PX4], ids=["ardupilot", "px4"])
def test_signed_both_ways(key, autopilot):
    with _fake(autopilot, signing_key(key)) as v:
        run = cli("upload", SQUARE, "--connect", v.conn, "--signing-key", key, "--json")
    assert run.code == 0, run.err
    assert run.summary["signed"] is True
    assert run.summary["firmware"] == ("ardupilot" if autopilot == AUTOPILOT_ARDUPILOT else "px4")
    sent = sent_lists(SQUARE, Firmware(run.summary["firmware"]))["mission"]
    assert same(v.vehicle.store[0], sent) and v.rejected == 0 and not v.errors


def test_signed_vehicle_refuses_an_unsigned_ground_station():
    with _fake(AUTOPILOT_PX4, signing_key(PASSPHRASE)) as v:
        run = cli("upload", SQUARE, "--connect", v.conn, *FAST_FAIL)
    assert run.code == 1
    assert run.error_line().startswith(f"error: {v.conn}: ")
    assert v.rejected > 0 and v.vehicle.store[0] == [] and not v.errors


def test_refused_upload_names_the_item_and_the_reason():
    fake = FakeVehicle(refuse_at=(3, MissionResult.INVALID_PARAM7))
    with _fake(AUTOPILOT_ARDUPILOT, vehicle=fake) as v:
        run = cli("upload", SQUARE, "--connect", v.conn)
    assert run.code == 1
    n = len(sent_lists(SQUARE, Firmware.ARDUPILOT)["mission"])  # with ArduPilot's home item
    line = run.error_line()
    assert f"refused the upload at mission item 3 of {n}: INVALID_PARAM7" in line, line
    assert len(fake.store[0]) == 3 and not v.errors  # ArduPilot-like: kept the items before the refusal


def _slow_failures():
    """Runs that can only end by waiting out the 5 s heartbeat wait: no vehicle, or none we accept."""
    dead = f"udpout:127.0.0.1:{free_udp_port()}"
    wrong_key = _fake(AUTOPILOT_PX4, signing_key("another key"))
    unsigned = _fake(AUTOPILOT_PX4, None)
    cases = {
        "dead link": (None, ("upload", SQUARE, "--connect", dead, *FAST_FAIL)),
        "vehicle signed with another key": (wrong_key, ("upload", SQUARE, "--connect", wrong_key.conn,
                                                        "--signing-key", HEX_KEY, *FAST_FAIL)),
        "vehicle unsigned": (unsigned, ("upload", SQUARE, "--connect", unsigned.conn, "--signing-key", PASSPHRASE,
                                        *FAST_FAIL)),
        "dead link, download": (None, ("download", "--connect", dead, "-o", "/nonexistent/never.plan", *FAST_FAIL)),
        "dead link, clear": (None, ("clear", "--connect", dead, *FAST_FAIL)),
    }
    return cases


SLOW = ["dead link", "vehicle signed with another key", "vehicle unsigned", "dead link, download", "dead link, clear"]


@pytest.fixture(scope="module")
def slow_runs():
    cases = _slow_failures()
    vehicles = [v for v, _ in cases.values() if v is not None]
    try:
        with ThreadPoolExecutor(max_workers=len(cases)) as pool:
            futures = {name: (v, pool.submit(cli, *argv)) for name, (v, argv) in cases.items()}
            yield {name: (v, f.result()) for name, (v, f) in futures.items()}
    finally:
        for v in vehicles:
            v.stop()


@pytest.mark.parametrize("name", SLOW)
def test_no_acceptable_vehicle_fails_in_bounded_time(slow_runs, name):
    v, run = slow_runs[name]
    assert run.code == 1, run.err
    line = run.error_line()
    conn = v.conn if v is not None else line.split(": ")[1]
    assert line.startswith(f"error: {conn}: no heartbeat from a vehicle on {conn} within 5 s"), line
    assert run.seconds < 8.0
    if v is not None:
        assert v.vehicle.store[0] == [] and not v.errors
