"""The mock vehicle on real sockets (127.0.0.1): fault profiles, ``MockRunner``, ``sim`` and ``--connect sim``.

The mock's protocol is checked against independent clients: MAVSDK 4.1.0's GROUND_STATION
MissionRaw client uploads to it and downloads from it (ArduPilot flavour with legacy and INT
requests, PX4 with INT), and our own ``upload`` command runs against it under every profile.
Each test starts its own runner on a free port and always stops it.
"""

from __future__ import annotations

import io
import json
import math
import shutil
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest
from interop import FIXTURES

from uavpath_mission.cli import sim_cmd
from uavpath_mission.cli.main import main
from uavpath_mission.cli.show_cmd import read_mission_file
from uavpath_mission.errors import InputError
from uavpath_mission.geo.frames import Home
from uavpath_mission.link.connections import parse_connection
from uavpath_mission.link.messages import (
    Address,
    Heartbeat,
    MissionCount,
    MissionItemInt,
    MissionRequestInt,
    MissionResult,
    StatusText,
)
from uavpath_mission.link.server import VehicleMissionServer
from uavpath_mission.link.signing import signing_key
from uavpath_mission.mission.convert import for_firmware
from uavpath_mission.mission.items import Firmware, MissionItem
from uavpath_mission.sim import faults
from uavpath_mission.sim.faults import (
    CLEAN,
    DOWNLINK,
    FIXTURES_ENV,
    UPLINK,
    Direction,
    FaultProfile,
    FaultyLink,
    available_profiles,
    fixtures_dir,
    fixtures_dirs,
    load_profile,
)
from uavpath_mission.sim.ports import free_udp_port
from uavpath_mission.sim.runner import MockRunner, embedded
from uavpath_mission.sim.vehicle import MockVehicle

FIXTURE_PLAN = FIXTURES / "qgc" / "simple_square.plan"
HOME = Home(47.397742, 8.545594, 488.0)
FAST_FAIL = ["--timeout", "0.3", "--retries", "3"]
PASSPHRASE = "mock vehicle signing"
PROFILES = ["clean", "flaky-nack", "lossy-radio-20", "lossy-radio-70", "reboot-mid-upload", "silent"]
A = Address(255, 190, 1, 1)


# -- helpers -------------------------------------------------------------------------------------

@dataclass
class Run:
    code: int
    out: str
    err: str
    seconds: float


def cli(*argv) -> Run:
    out, err = io.StringIO(), io.StringIO()
    started = time.monotonic()
    code = main([str(a) for a in argv], stdout=out, stderr=err)
    return Run(code, out.getvalue(), err.getvalue(), time.monotonic() - started)


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory) -> Path:
    """QGC's simple square with a polygon fence and two rally points: all three lists."""
    data = json.loads(FIXTURE_PLAN.read_text())
    data["geoFence"]["polygons"] = [{"inclusion": True, "version": 1, "polygon": [
        [47.3995, 8.5430], [47.3995, 8.5480], [47.3955, 8.5480], [47.3955, 8.5430]]}]
    data["rallyPoints"]["points"] = [[47.3980, 8.5450, 30.0], [47.3970, 8.5460, 25.0]]
    path = tmp_path_factory.mktemp("plans") / "square.plan"
    path.write_text(json.dumps(data))
    return path


def sent_lists(path: Path, firmware: Firmware) -> dict[str, tuple[MissionItem, ...]]:
    plan = for_firmware(read_mission_file(path, firmware), firmware)
    return {n: tuple(getattr(plan, n)) for n in ("mission", "fence", "rally")}


def same(a, b) -> bool:
    return len(a) == len(b) and all(x.same_as(y) for x, y in zip(a, b))


def holds_exactly(runner: MockRunner, expected: dict[str, tuple[MissionItem, ...]]) -> bool:
    lists = runner.server.lists
    return all(same(lists[name], items) for name, items in expected.items())


def mock(firmware: Firmware, profile: FaultProfile = CLEAN, *, vehicle_listens: bool = True,
         require_signing: bytes | None = None, **kw) -> tuple[MockRunner, str]:
    """A started MockVehicle runner and the connection string of the ground-station side."""
    port = free_udp_port()
    side, gcs = ("udpin", "udpout") if vehicle_listens else ("udpout", "udpin")
    runner = MockRunner(lambda: MockVehicle(firmware=firmware, home=HOME, **kw),
                        parse_connection(f"{side}:127.0.0.1:{port}"), profile=profile,
                        require_signing=require_signing).start()
    return runner, f"{gcs}:127.0.0.1:{port}"


def items(n: int, mission_type: int = 0) -> list[MissionItem]:
    command = {0: 16, 1: 5001, 2: 5100}[mission_type]
    return [MissionItem(seq=i, frame=3 if mission_type != 1 else 0, command=command,
                        param1=4.0 if mission_type == 1 else float(i % 3),
                        param4=math.nan if mission_type == 0 and i % 2 else 0.0,
                        x=473_977_000 + 370 * i, y=85_455_000 - 110 * i, z=30.0 + 0.5 * i if mission_type != 1 else 0.0,
                        current=int(i == 0), mission_type=mission_type) for i in range(n)]


# -- profiles ------------------------------------------------------------------------------------

def test_every_fixture_loads_and_the_named_ones_say_what_they_promise():
    names = sorted(p.stem for p in fixtures_dir().glob("*.toml"))
    assert set(PROFILES) <= set(names)
    for name in names:
        p = load_profile(name)
        assert p.name == name and p.summary()
    assert load_profile("clean") == FaultProfile(name="clean", description=load_profile("clean").description)
    lossy = load_profile("lossy-radio-20")
    assert lossy.uplink == lossy.downlink == Direction(loss=0.2, duplicate=0.1, delay_ms=30.0)
    assert load_profile("lossy-radio-70").uplink.loss == 0.7
    nack = load_profile("flaky-nack")
    assert (nack.nack_item, nack.nack_result) == (3, MissionResult.INVALID_PARAM7)
    reboot = load_profile("reboot-mid-upload")
    assert reboot.reboot_after_items == 3 and reboot.reboot_silence_s > 0
    assert load_profile("silent").silent
    assert load_profile(fixtures_dir() / "silent.toml").silent  # a path works too


@pytest.mark.parametrize("text, key", [
    ("lose = 0.2", "lose"),
    ("loss = 1.5", "loss"),
    ("loss = true", "loss"),
    ("[uplink]\nloss = -0.1", "uplink.loss"),
    ("[downlink]\njitter = 3", "downlink.jitter"),
    ("uplink = 3", "uplink"),
    ("nack_item = -1", "nack_item"),
    ("nack_item = 2.0", "nack_item"),
    ("nack_result = 'NOPE'", "nack_result"),
    ("nack_result = 0", "nack_result"),
    ("reboot_after_items = 0", "reboot_after_items"),
    ("reboot_silence_s = 1e9", "reboot_silence_s"),
    ("silent = 'yes'", "silent"),
    ("seed = 'x'", "seed"),
    ("delay_ms = nan", "delay_ms"),
])
def test_a_bad_profile_names_its_file_and_key(tmp_path, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    with pytest.raises(InputError) as err:
        load_profile(path)
    assert str(path) in str(err.value) and f": {key}: " in str(err.value)


def test_bad_toml_and_unknown_names_are_input_errors(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("loss = = 1\n")
    with pytest.raises(InputError, match="broken.toml: not valid TOML"):
        load_profile(path)
    with pytest.raises(InputError, match=r"'no-such-profile' not found \(available: .*lossy-radio-20"):
        load_profile("no-such-profile")
    with pytest.raises(InputError, match="cannot read"):
        load_profile(tmp_path / "missing.toml")


@pytest.fixture
def three_places(tmp_path, monkeypatch):
    """A $UAVPATH_SITL_FIXTURES folder and an installed prefix, each with real copies of shipped profiles."""
    source = faults.SOURCE_FIXTURES
    env, prefix = tmp_path / "env", tmp_path / "prefix"
    installed = prefix / "share" / "uavpath-mission" / "sitl_fixtures"
    env.mkdir()
    installed.mkdir(parents=True)
    radio = (source / "lossy-radio-20.toml").read_text()
    assert "seed = 20\n" in radio
    (env / "lossy-radio-20.toml").write_text(radio.replace("seed = 20\n", "seed = 99\n"))
    (installed / "lossy-radio-20.toml").write_text(radio.replace("seed = 20\n", "seed = 7\n"))
    shutil.copy(source / "flaky-nack.toml", installed / "installed-only.toml")
    monkeypatch.setattr(sys, "prefix", str(prefix))
    monkeypatch.delenv(FIXTURES_ENV, raising=False)
    return env, installed


def test_profiles_are_looked_up_in_the_env_folder_the_source_tree_then_the_installed_copy(three_places, monkeypatch):
    env, installed = three_places
    assert fixtures_dirs() == [faults.SOURCE_FIXTURES, installed] and fixtures_dir() == faults.SOURCE_FIXTURES
    assert load_profile("lossy-radio-20").seed == 20  # the source tree's comes before the installed copy
    p = load_profile("installed-only")  # only installed: still found
    assert (p.name, p.nack_item) == ("installed-only", 3)
    monkeypatch.setenv(FIXTURES_ENV, str(env))
    assert fixtures_dirs() == [env, faults.SOURCE_FIXTURES, installed]
    assert load_profile("lossy-radio-20").seed == 99  # the env folder comes first...
    assert load_profile("flaky-nack").nack_item == 3  # ...and what it lacks is looked up further on
    # An installed copy: no source tree above the package. The files installed under sys.prefix serve.
    monkeypatch.delenv(FIXTURES_ENV)
    monkeypatch.setattr(faults, "SOURCE_FIXTURES", env.parent / "no-source-tree")
    assert fixtures_dirs() == [installed] and fixtures_dir() == installed
    assert load_profile("lossy-radio-20").seed == 7 and load_profile("installed-only").nack_item == 3
    assert load_profile("clean") == CLEAN  # built in: no file anywhere is needed
    assert available_profiles() == ["clean", "installed-only", "lossy-radio-20"]


def test_an_unknown_profile_name_lists_what_is_available_and_where_it_looked(three_places, monkeypatch):
    env, installed = three_places
    monkeypatch.setenv(FIXTURES_ENV, str(env / "nowhere"))
    with pytest.raises(InputError) as err:
        load_profile("lossy-radio-21")
    text = str(err.value)
    assert "\n" not in text and text.startswith("fault profile 'lossy-radio-21' not found (available: ")
    names = text.partition("available: ")[2].partition(";")[0].split(", ")
    assert names == available_profiles() and {"clean", "installed-only", "lossy-radio-20", "silent"} <= set(names)
    assert f"looked in {env / 'nowhere'} (missing), {faults.SOURCE_FIXTURES}, {installed})" in text
    run = cli("sim", "--listen", "udpin:127.0.0.1:1", "--profile", "lossy-radio-21", "--duration", "0.1")
    assert run.code == 2 and "installed-only" in run.err and len(run.err.strip().splitlines()) == 1, run.err


def test_direction_tables_override_the_shared_keys(tmp_path):
    path = tmp_path / "one-way.toml"
    path.write_text("seed = 7\nloss = 0.1\ndelay_ms = 5\nnack_result = 'MAV_MISSION_DENIED'\n"
                    "[uplink]\nloss = 0.3\n[downlink]\nduplicate = 0.5\n")
    p = load_profile(path)
    assert p.name == "one-way" and p.seed == 7 and p.nack_result == MissionResult.DENIED
    assert p.uplink == Direction(loss=0.3, duplicate=0.0, delay_ms=5.0)
    assert p.downlink == Direction(loss=0.1, duplicate=0.5, delay_ms=5.0)


# -- FaultyLink ----------------------------------------------------------------------------------

def _count(n: int) -> list:
    return [MissionCount(A, i) for i in range(n)]


def test_faulty_link_is_seeded_per_direction():
    profile = FaultProfile(uplink=Direction(loss=0.3, duplicate=0.2), downlink=Direction(loss=0.5), seed=4)
    a, b = FaultyLink(profile), FaultyLink(profile)
    for t in range(50):  # the same seed: the same faults, message for message
        assert a.incoming(_count(3), t) == b.incoming(_count(3), t)
        assert a.outgoing(_count(3), t) == b.outgoing(_count(3), t)
    busy, quiet = FaultyLink(profile), FaultyLink(profile)
    busy.incoming(_count(100), 0.0)  # the downlink's stream does not depend on the uplink's traffic
    assert busy.outgoing(_count(50), 0.0) == quiet.outgoing(_count(50), 0.0)
    other = FaultyLink(FaultProfile(uplink=profile.uplink, downlink=profile.downlink, seed=5))
    assert [other.incoming(_count(3), t) for t in range(50)] != [FaultyLink(profile).incoming(_count(3), t)
                                                                 for t in range(50)]


def test_loss_and_duplication_rates():
    link = FaultyLink(FaultProfile(uplink=Direction(loss=0.2, duplicate=0.1), seed=1))
    got = link.incoming(_count(5000), 0.0)
    c = link.counters[UPLINK]
    assert c.offered == 5000 and 900 < c.dropped < 1100 and 300 < c.duplicated < 500
    assert len(got) == 5000 - c.dropped + c.duplicated
    assert link.outgoing(_count(100), 0.0) == _count(100)  # the downlink is clean
    assert link.counters[DOWNLINK].dropped == 0


def test_delays_hold_messages_back_and_reorder_them():
    link = FaultyLink(FaultProfile(downlink=Direction(delay_ms=50.0), seed=2))
    sent = _count(40)
    assert link.outgoing(sent, 10.0) == []
    assert 10.0 <= link.next_due_s <= 10.05
    early = link.due(10.025)
    assert early.incoming == [] and 0 < len(early.outgoing) < len(sent)
    late = link.due(10.06).outgoing
    got = early.outgoing + late
    assert sorted(got, key=lambda m: m.count) == sent
    assert got != sent  # overtaken
    assert link.due(11.0) == ([], []) and link.next_due_s is None


def test_mute_drops_everything_until_it_ends_and_silent_lets_only_heartbeats_out():
    link = FaultyLink(FaultProfile(uplink=Direction(delay_ms=100.0)))
    link.incoming(_count(5), 0.0)
    link.mute(3.0)
    assert link.due(1.0) == ([], [])  # the ones in flight are lost too
    assert link.incoming(_count(2), 2.9) == [] and link.outgoing(_count(2), 2.9) == []
    assert link.outgoing(_count(2), 3.0) == _count(2)
    silent = FaultyLink(FaultProfile(silent=True))
    hb = Heartbeat(Address(1, 1), 2, 3)
    assert silent.outgoing([hb, StatusText(A, 4, "x"), *_count(2)], 0.0) == [hb]
    assert silent.incoming(_count(2), 0.0) == _count(2)


def test_profile_values_are_checked():
    with pytest.raises(ValueError):
        Direction(loss=2.0)
    with pytest.raises(ValueError):
        FaultProfile(nack_item=1, nack_result=MissionResult.ACCEPTED)
    with pytest.raises(ValueError):
        FaultProfile(reboot_after_items=0)


# -- MAVSDK's MissionRaw client against the mock ---------------------------------------------------

MAVSDK_CASES = [(Firmware.ARDUPILOT, "legacy", True), (Firmware.ARDUPILOT, "int", False),
                (Firmware.PX4, "int", True), (Firmware.PX4, "int", False)]


def _mavsdk_round_trip(firmware: Firmware, request_kind: str, vehicle_listens: bool) -> None:
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw import MissionRaw

    from uavpath_mission.link.mavsdk_link import from_mavsdk, to_mavsdk

    runner, gcs_conn = mock(firmware, vehicle_listens=vehicle_listens, request_kind=request_kind)
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    gcs = mr = None
    try:
        gcs = Mavsdk(config)
        kind, _, where = gcs_conn.partition(":")
        assert gcs.add_any_connection(f"{kind}://{where}") is not None
        system = gcs.first_autopilot(5.0)
        assert system is not None, "MAVSDK heard no autopilot from the mock"
        mr = MissionRaw(system)
        mission, fence, rally = items(6, 0), items(4, 1), items(2, 2)
        mr.upload_mission([to_mavsdk(i) for i in mission])
        mr.upload_geofence([to_mavsdk(i) for i in fence])
        mr.upload_rally_points([to_mavsdk(i) for i in rally])
        lists = runner.server.lists
        assert same(lists["mission"], mission) and same(lists["fence"], fence) and same(lists["rally"], rally)
        back = [from_mavsdk(r) for r in mr.download_mission()]
        expected = runner.server.served(0)
        assert same(back, expected)
        if firmware is Firmware.ARDUPILOT:  # seq 0 comes back as the vehicle's home
            assert (back[0].x, back[0].y, back[0].frame, back[0].z) == (473_977_420, 85_455_940, 0, 488.0)
            assert same(back[1:], mission[1:])
        else:
            assert same(back, mission)
        assert same([from_mavsdk(r) for r in mr.download_geofence()], fence)
        assert same([from_mavsdk(r) for r in mr.download_rallypoints()], rally)
        assert any("mission upload of 6 items accepted" in e for e in runner.events)
    finally:
        if mr is not None:
            mr.destroy()
        if gcs is not None:
            gcs.destroy()
        config.destroy()
        runner.stop()
    assert runner.error is None


@pytest.mark.parametrize("firmware, request_kind, vehicle_listens", MAVSDK_CASES,
                         ids=[f"{f.value}-{k}-{'udpin' if v else 'udpout'}" for f, k, v in MAVSDK_CASES])
def test_mavsdk_mission_raw_uploads_to_and_downloads_from_the_mock(firmware, request_kind, vehicle_listens):
    pytest.importorskip("mavsdk")
    _mavsdk_round_trip(firmware, request_kind, vehicle_listens)


# -- our own upload command against the mock, under every profile ----------------------------------

@dataclass
class Case:
    profile: str
    firmware: Firmware
    extra: tuple = ()
    signing: str | None = None  # the vehicle requires this key
    gcs_key: str | None = None  # the ground station signs with this key


CASES = {
    "clean-ardupilot": Case("clean", Firmware.ARDUPILOT),
    "clean-px4": Case("clean", Firmware.PX4),
    "lossy20-ardupilot": Case("lossy-radio-20", Firmware.ARDUPILOT),
    "lossy20-px4": Case("lossy-radio-20", Firmware.PX4),
    "lossy70-ardupilot": Case("lossy-radio-70", Firmware.ARDUPILOT, tuple(FAST_FAIL)),
    "nack-ardupilot": Case("flaky-nack", Firmware.ARDUPILOT),
    "nack-px4": Case("flaky-nack", Firmware.PX4),
    "reboot-ardupilot": Case("reboot-mid-upload", Firmware.ARDUPILOT, tuple(FAST_FAIL)),
    "reboot-px4": Case("reboot-mid-upload", Firmware.PX4, tuple(FAST_FAIL)),
    "reboot-default-timing": Case("reboot-mid-upload", Firmware.PX4),
    "silent": Case("silent", Firmware.PX4, tuple(FAST_FAIL)),
    "signed": Case("clean", Firmware.ARDUPILOT, signing=PASSPHRASE, gcs_key=PASSPHRASE),
    "unsigned-to-signed": Case("clean", Firmware.ARDUPILOT, tuple(FAST_FAIL), signing=PASSPHRASE),
    "wrong-key": Case("clean", Firmware.PX4, tuple(FAST_FAIL), signing=PASSPHRASE, gcs_key="another key"),
}


@dataclass
class Result:
    run: Run
    runner: MockRunner
    expected: dict


def _upload_case(case: Case, plan_file: Path) -> Result:
    key = None if case.signing is None else signing_key(case.signing)
    runner, gcs_conn = mock(case.firmware, load_profile(case.profile), require_signing=key)
    try:
        argv = ["upload", plan_file, "--connect", gcs_conn, *case.extra]
        if case.gcs_key is not None:
            argv += ["--signing-key", case.gcs_key]
        run = cli(*argv)
    finally:
        runner.stop()
    return Result(run, runner, sent_lists(plan_file, case.firmware))


@pytest.fixture(scope="module")
def uploads(plan_file):
    """Every case at once, each on its own mock and port, so the timeouts overlap."""
    with ThreadPoolExecutor(max_workers=len(CASES)) as pool:
        futures = {name: pool.submit(_upload_case, case, plan_file) for name, case in CASES.items()}
        return {name: f.result() for name, f in futures.items()}


@pytest.mark.parametrize("name", ["clean-ardupilot", "clean-px4", "lossy20-ardupilot", "lossy20-px4", "signed"])
def test_uploads_that_must_succeed(uploads, name):
    r = uploads[name]
    assert r.run.code == 0, r.run.err
    n = len(r.expected["mission"])  # ArduPilot's has the home item too
    assert r.run.out.startswith(f"uploaded and verified {n} mission items, 4 fence items, 2 rally items"), r.run.out
    assert holds_exactly(r.runner, r.expected)
    assert r.runner.error is None
    if name.startswith("lossy"):
        c = r.runner.link.counters
        assert c[UPLINK].dropped and c[DOWNLINK].dropped and c[DOWNLINK].duplicated


@pytest.mark.parametrize("name", ["nack-ardupilot", "nack-px4"])
def test_a_nack_of_item_3_fails_the_upload_naming_item_and_reason(uploads, name):
    r = uploads[name]
    assert r.run.code == 1
    line = r.run.err.strip()
    assert line.startswith("error: ") and "mission item 3 of" in line and "INVALID_PARAM7" in line, line
    lists = r.runner.server.lists
    if r.runner.vehicle.firmware is Firmware.PX4:
        assert lists["mission"] == ()  # atomic: the old (empty) mission stays
    else:
        assert same(lists["mission"], r.expected["mission"][:3])  # itemwise: what came before item 3


@pytest.mark.parametrize("name", ["reboot-ardupilot", "reboot-px4", "reboot-default-timing", "lossy70-ardupilot"])
def test_a_reboot_or_a_dying_link_is_never_a_false_success(uploads, name):
    r = uploads[name]
    assert r.run.code in (0, 1), r.run.err
    if r.run.code == 0:
        assert holds_exactly(r.runner, r.expected), "exit 0 for an upload the vehicle does not hold"
    else:
        assert r.run.err.startswith("error: ") and len(r.run.err.splitlines()) == 1, r.run.err
    if name.startswith("reboot"):
        assert r.runner.rebooted and any("rebooted after 3 upload items" in e for e in r.runner.events)
        # The mock vehicle itself was power-cycled (``MockVehicle.reboot``), not only its server.
        assert sum(e.endswith(" s: power cycled") for e in r.runner.vehicle.events) == 1
        if r.run.code == 1:
            # Gave up before the vehicle came back: it holds what its storage kept of the transfer.
            held = r.runner.server.lists["mission"]
            if r.runner.vehicle.firmware is Firmware.PX4:
                assert held == ()  # atomic storage: the old (empty) mission
            else:
                assert same(held, r.expected["mission"][:3])  # itemwise: the 3 items taken before the reboot
            assert "upload failed" in r.run.err or "not verified" in r.run.err, r.run.err


def test_an_upload_started_again_after_the_reboot_verifies(plan_file):
    """The uploader starts a transfer that died of silence again; once the vehicle is back it verifies."""
    runner, conn = mock(Firmware.ARDUPILOT, load_profile("reboot-mid-upload"))
    try:
        run = cli("upload", plan_file, "--connect", conn)  # default timing: 1.5 s x 6 outlasts the 3 s silence
    finally:
        runner.stop()
    assert run.code == 0, run.err
    assert holds_exactly(runner, sent_lists(plan_file, Firmware.ARDUPILOT))
    assert sum("rebooted" in e for e in runner.events) == 1


def test_a_silent_vehicle_is_found_but_the_upload_times_out(uploads):
    r = uploads["silent"]
    assert r.run.code == 1 and "mission upload failed" in r.run.err, r.run.err
    assert r.runner.server.lists["mission"] == ()


@pytest.mark.parametrize("name", ["unsigned-to-signed", "wrong-key"])
def test_a_vehicle_requiring_signing_ignores_unsigned_and_wrongly_signed_stations(uploads, name):
    r = uploads[name]
    assert r.run.code == 1 and r.run.err.startswith("error: "), r.run.err
    assert r.runner.rejected > 0
    assert r.runner.server.lists["mission"] == ()


# -- the runner itself ---------------------------------------------------------------------------

def test_a_runner_that_cannot_open_its_link_raises_at_once(tmp_path):
    from uavpath_mission.errors import LinkError

    made: list = []
    runner = MockRunner(lambda: made.append(1), parse_connection(str(tmp_path / "no-such-tty")))
    with pytest.raises(LinkError, match="cannot open connection"):
        runner.start()
    assert not runner.running and made == []  # no vehicle was made for a link that never opened
    runner.stop()  # harmless


def _heard(gcs, seconds: float) -> list:
    """Everything the vehicle sends in the next ``seconds``."""
    out, end = [], time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        msg = gcs.recv(left)
        if msg is not None:
            out.append(msg)
    return out


def _next_request(gcs, timeout_s: float = 2.0) -> MissionRequestInt:
    end = time.monotonic() + timeout_s
    while (left := end - time.monotonic()) > 0:
        msg = gcs.recv(left)
        if isinstance(msg, MissionRequestInt):
            return msg
    raise AssertionError(f"no MISSION_REQUEST_INT within {timeout_s} s")


@pytest.mark.parametrize("firmware", [Firmware.ARDUPILOT, Firmware.PX4])
def test_a_reboot_power_cycles_a_bare_server_and_the_old_transfer_cannot_be_resumed(firmware):
    """A factory may give a bare VehicleMissionServer (no ``reboot``): the runner power-cycles it."""
    from uavpath_mission.link.pymavlink_transport import PymavlinkTransport

    port, sent = free_udp_port(), items(6)
    profile = FaultProfile(reboot_after_items=3, reboot_silence_s=0.3)
    runner = MockRunner(lambda: VehicleMissionServer(firmware=firmware), parse_connection(f"udpin:127.0.0.1:{port}"),
                        profile=profile).start()
    gcs = PymavlinkTransport.open(parse_connection(f"udpout:127.0.0.1:{port}"), signing_key=None)
    try:
        gcs.send(MissionCount(A, 6))
        for seq in range(3):
            assert _next_request(gcs).seq == seq
            gcs.send(MissionItemInt(A, sent[seq]))
        assert _heard(gcs, 0.6) == []  # the answer to item 2 died with the power, then 0.3 s of silence
        assert runner.rebooted and not runner.server.busy
        gcs.send(MissionItemInt(A, sent[3]))  # go on where it stopped: the vehicle knows no such transfer
        assert _heard(gcs, 0.5) == []
        gcs.send(MissionCount(A, 6))  # it is up again: a new upload is served
        assert _next_request(gcs).seq == 0
    finally:
        gcs.close()
        runner.stop()
    assert runner.error is None
    kept = 3 if firmware is Firmware.ARDUPILOT else 0  # itemwise storage keeps the items taken; atomic none
    assert same(runner.server.lists["mission"], sent[:kept])
    fault = next(i for i, e in enumerate(runner.events) if "rebooted after 3 upload items" in e)
    lost = next(i for i, e in enumerate(runner.events)
                if f"lost to a power cycle while waiting for item 3 ({kept} items stored)" in e)
    assert fault < lost


def test_the_mock_streams_to_the_ground_station_it_heard_from_last():
    """Not to every address it ever heard from (pymavlink's udpin default): a closed ground
    station's port may be given to another ground station's socket, which would then hear this
    vehicle too."""
    from uavpath_mission.link.pymavlink_transport import PymavlinkTransport

    runner, conn = embedded(Firmware.ARDUPILOT, HOME, speed=20.0)  # 20 HEARTBEATs a second
    first, second = (PymavlinkTransport.open(conn, signing_key=None) for _ in range(2))
    hello = Heartbeat(Address(255, 190, 0, 0), 6, 8, 0, 0, 4)  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID
    def takes_over(speaker, other):
        """``speaker`` speaks; once it is answered, ``other`` hears nothing more."""
        speaker.send(hello)
        end = time.monotonic() + 5.0
        while speaker.recv(max(0.0, end - time.monotonic())) is None:
            assert time.monotonic() < end, "the mock did not answer"
        _heard(other, 0.1)  # sent before the mock heard the speaker: already in other's buffer
        assert _heard(other, 0.5) == []
        assert any(isinstance(m, Heartbeat) for m in _heard(speaker, 0.5))

    try:
        first.send(hello)
        assert any(isinstance(m, Heartbeat) for m in _heard(first, 0.5))
        takes_over(second, first)
        takes_over(first, second)  # the first speaks again: the stream comes back to it
    finally:
        first.close()
        second.close()
        runner.stop()
    assert runner.error is None


def test_a_runner_is_a_context_manager_and_starts_once():
    port = free_udp_port()
    with MockRunner(lambda: MockVehicle(firmware=Firmware.PX4, home=HOME),
                    parse_connection(f"udpin:127.0.0.1:{port}")) as runner:
        assert runner.running and runner.vehicle is not None
        with pytest.raises(RuntimeError, match="starts once"):
            runner.start()
    assert not runner.running and runner.transport is None and runner.error is None


def test_embedded_mock_is_reached_by_the_connection_it_returns(plan_file):
    runner, conn = embedded(Firmware.PX4, HOME)
    try:
        assert conn.kind == "udpout" and conn.host == "127.0.0.1"
        run = cli("upload", plan_file, "--connect", conn.text)
    finally:
        runner.stop()
    assert run.code == 0, run.err
    assert holds_exactly(runner, sent_lists(plan_file, Firmware.PX4))
    assert not runner.running


def test_embedded_args_swap_the_connection_of_a_link_command(plan_file):
    import argparse

    args = argparse.Namespace(connect=sim_cmd.sim_connection("sim"), signing_key=signing_key(PASSPHRASE),
                              backend="pymavlink", other=1)
    err = io.StringIO()
    with sim_cmd.embedded_args(args, err, firmware=Firmware.PX4) as sim_args:
        assert sim_args.connect.kind == "udpout" and sim_args.other == 1 and args.connect.kind == "sim"
        signed = cli("upload", plan_file, "--connect", sim_args.connect.text, "--signing-key", PASSPHRASE)
        unsigned = cli("upload", plan_file, "--connect", sim_args.connect.text, *FAST_FAIL)
    assert signed.code == 0 and unsigned.code == 1, (signed.err, unsigned.err)
    assert "no hardware" in err.getvalue()


def test_embedded_link_passes_real_connections_through_and_starts_a_mock_for_sim(plan_file):
    err = io.StringIO()
    real = parse_connection("udpout:127.0.0.1:14550")
    with sim_cmd.embedded_link(real, firmware=Firmware.PX4, home=HOME, stderr=err) as conn:
        assert conn is real
    assert err.getvalue() == ""
    placeholder = sim_cmd.sim_connection("sim:flaky-nack")
    assert placeholder.kind == "sim" and sim_cmd.is_sim("sim") and sim_cmd.is_sim("SIM:clean")
    assert not sim_cmd.is_sim("simulator:1") and not sim_cmd.is_sim("udpin:sim:1")
    with sim_cmd.embedded_link(placeholder, firmware=Firmware.ARDUPILOT, home=HOME, stderr=err) as conn:
        assert conn.kind == "udpout"
        run = cli("upload", plan_file, "--connect", conn.text)
    assert run.code == 1 and "item 3 of 6: INVALID_PARAM7" in run.err, run.err  # the profile is played
    assert err.getvalue().startswith("no hardware: sim:flaky-nack is an embedded mock ArduPilot vehicle on 127.0.0.1:")
    import argparse

    with pytest.raises(argparse.ArgumentTypeError, match="no-such"):
        sim_cmd.sim_connection("sim:no-such")


# -- ``uavpath-mission sim`` ------------------------------------------------------------------------

def test_sim_command_runs_for_its_duration_and_reports_each_transfer(plan_file):
    port = free_udp_port()
    result: dict = {}

    def serve():
        result["run"] = cli("sim", "--listen", f"udpin:127.0.0.1:{port}", "--firmware", "px4", "--duration", "3",
                            "--home", "47.397742,8.545594,488", "--capacity", "100")

    t = threading.Thread(target=serve)
    t.start()
    try:
        time.sleep(0.3)
        up = cli("upload", plan_file, "--connect", f"udpout:127.0.0.1:{port}")
    finally:
        t.join(timeout=10.0)
    assert not t.is_alive()
    run = result["run"]
    assert up.code == 0, up.err
    assert run.code == 0, run.err
    lines = run.out.splitlines()
    assert lines[0] == f"mock PX4 vehicle on udpin:127.0.0.1:{port} (profile clean: clean link)"
    assert any(line.endswith("s: mission upload of 5 items accepted") for line in lines[1:]), run.out
    assert any("fence upload of 4 items accepted" in line for line in lines)
    assert 3.0 <= run.seconds < 6.0


def test_sim_command_options_are_checked():
    assert cli("sim", "--listen", "udpin:127.0.0.1:1", "--profile", "no-such").code == 2
    assert cli("sim", "--listen", "nonsense").code == 2
    assert cli("sim", "--listen", "udpin:127.0.0.1:1", "--home", "91,0,0").code == 2
    assert cli("sim", "--listen", "udpin:127.0.0.1:1", "--duration", "0").code == 2
    assert cli("sim", "--listen", "udpin:127.0.0.1:1", "--capacity", "-1").code == 2
    for bad in ("-1", "nan", "10001", "high"):
        run = cli("sim", "--listen", "udpin:127.0.0.1:1", "--rtl-alt", bad)
        assert run.code == 2 and "--rtl-alt" in run.err and run.err.count("\n") == 1, run.err
    # the vehicle's return altitude goes to the mock; unset, it is the firmware's default
    assert sim_cmd._vehicle_factory(Firmware.PX4, HOME, 700, 25.0)().rtl_alt_m == 25.0
    assert sim_cmd._vehicle_factory(Firmware.PX4, HOME)().rtl_alt_m == 60.0
    assert sim_cmd._vehicle_factory(Firmware.ARDUPILOT, HOME)().rtl_alt_m == 15.0


def test_sim_command_with_signing_and_a_profile_file_then_ctrl_c(monkeypatch):
    """Ctrl-C (KeyboardInterrupt in the main thread) stops the runner; the CLI exits 130."""
    seen: list[MockRunner] = []
    real_join = MockRunner.join

    def join(self, timeout_s=None):
        seen.append(self)
        if len(seen) > 3:
            raise KeyboardInterrupt
        return real_join(self, timeout_s)

    monkeypatch.setattr(MockRunner, "join", join)
    port = free_udp_port()
    run = cli("sim", "--listen", f"udpin:127.0.0.1:{port}", "--profile", str(fixtures_dir() / "flaky-nack.toml"),
              "--require-signing", PASSPHRASE)
    assert run.code == 130 and run.err.strip() == "interrupted"
    assert run.out.startswith(f"mock ArduPilot vehicle on udpin:127.0.0.1:{port} (profile flaky-nack: "
                              "NACK of item 3 with INVALID_PARAM7, signed links only)")
    assert seen and not seen[0].running and seen[0].transport is None
