"""The vehicle-side mission server against our GCS clients over an in-memory link, in fake time."""

from __future__ import annotations

import heapq
import math
import random
from dataclasses import replace

import pytest

from uavpath_mission.link.client import ClearClient, DownloadClient, SetCurrentClient, UploadClient
from uavpath_mission.link.machine import Timing
from uavpath_mission.link.messages import (
    Address,
    CommandAck,
    CommandLong,
    Heartbeat,
    MissionAck,
    MissionClearAll,
    MissionCount,
    MissionCurrent,
    MissionItemInt,
    MissionRequest,
    MissionRequestInt,
    MissionRequestList,
    MissionResult,
    MissionSetCurrent,
    StatusText,
)
from uavpath_mission.link.server import VehicleMissionServer, check_item
from uavpath_mission.mission.items import Firmware, MissionItem

R = MissionResult
AP, PX4 = Firmware.ARDUPILOT, Firmware.PX4
GCS = Address(255, 190, 1, 1)  # what our clients send: to system 1, component 1
GCS2 = Address(254, 190, 1, 1)
HOME = MissionItem(seq=0, frame=0, command=16, x=473_977_420, y=85_455_940, z=488.0)


def make_items(n: int, mission_type: int = 0, salt: int = 0) -> list[MissionItem]:
    command, frame = {0: (16, 6), 1: (5003, 0), 2: (5100, 3)}[mission_type]
    return [MissionItem(seq=i, frame=frame, command=command, param1=float((i + salt) % 3 + 1),
                        param4=math.nan if mission_type == 0 and i % 2 else 0.0,
                        x=473_977_000 + 37 * i + salt, y=85_455_000 - 11 * i, z=30.0 + 0.5 * i + salt,
                        current=int(i == 0), mission_type=mission_type) for i in range(n)]


def same_list(a, b) -> bool:
    return len(a) == len(b) and all(x.same_as(y) for x, y in zip(a, b))


def server(firmware=AP, **kw) -> VehicleMissionServer:
    kw.setdefault("home", HOME)
    return VehicleMissionServer(firmware=firmware, **kw)


class Link:
    """Both directions in fake time; each message may be dropped, doubled and delayed (reordering)."""

    def __init__(self, seed: int = 0, loss: float = 0.0, dup: float = 0.0, max_delay_s: float = 0.0):
        self.rng = random.Random(seed)
        self.loss, self.dup, self.max_delay_s = loss, dup, max_delay_s
        self.queue: list = []
        self.n = 0
        self.sent: list = []  # (to, message) of everything offered to the link

    def send(self, messages, to: str, now: float) -> None:
        for m in messages:
            self.sent.append((to, m))
            copies = 0 if self.rng.random() < self.loss else 2 if self.rng.random() < self.dup else 1
            for _ in range(copies):
                self.n += 1
                heapq.heappush(self.queue, (now + 0.01 + self.rng.uniform(0, self.max_delay_s), self.n, to, m))

    def next_time(self):
        return self.queue[0][0] if self.queue else None

    def due(self, now: float):
        while self.queue and self.queue[0][0] <= now:
            _, _, to, m = heapq.heappop(self.queue)
            yield to, m


def run(client, srv, link=None, t_max=2000.0, now=0.0):
    """Run ``client`` against ``srv`` until it is done, then let in-flight traffic settle."""
    link = link or Link()
    link.send(client.start(now), "vehicle", now)
    for _ in range(2_000_000):
        if client.done and not link.queue and srv.deadline_s is None:
            return now
        times = [t for t in (client.deadline_s, srv.deadline_s, link.next_time()) if t is not None]
        assert times, "stalled: nobody waits for anything and the client is not done"
        now = max(now, min(times))
        assert now <= t_max, f"not done after {t_max} s of fake time"
        for to, m in link.due(now):
            if to == "vehicle":
                link.send(srv.receive(m, now), "gcs", now)
            else:
                link.send(client.receive(m, now), "vehicle", now)
        if client.deadline_s is not None and now >= client.deadline_s:
            link.send(client.poll(now), "vehicle", now)
        if srv.deadline_s is not None and now >= srv.deadline_s:
            link.send(srv.poll(now), "gcs", now)
    raise AssertionError("too many steps")


def upload(srv, items, mission_type=0, link=None, timing=None):
    client = UploadClient(items, mission_type=mission_type, timing=timing)
    run(client, srv, link)
    return client.outcome


def download(srv, mission_type=0, link=None, timing=None):
    client = DownloadClient(mission_type=mission_type, timing=timing)
    run(client, srv, link)
    return client.outcome


def expected_download(firmware, items, home=HOME):
    if firmware is AP and home is not None and items:
        return [replace(home, seq=0)] + list(items[1:])
    return list(items)


# -- clean round trips ----------------------------------------------------------------------------

@pytest.mark.parametrize("n", [1, 10, 300])
@pytest.mark.parametrize("firmware", [AP, PX4])
@pytest.mark.parametrize("request_kind", ["int", "legacy"])
@pytest.mark.parametrize("storage", ["itemwise", "atomic"])
def test_round_trip(n, firmware, request_kind, storage):
    srv = server(firmware, request_kind=request_kind, storage=storage)
    items = make_items(n)
    link = Link()
    up = upload(srv, items, link=link)
    assert up.ok and up.message == f"uploaded {n} mission items" and up.sent_items == n
    assert same_list(srv.lists["mission"], items)  # stored as uploaded, seq 0 included
    kind = MissionRequestInt if request_kind == "int" else MissionRequest
    requests = [m for to, m in link.sent if to == "gcs" and isinstance(m, (MissionRequest, MissionRequestInt))]
    assert len(requests) == n and all(type(m) is kind for m in requests)
    down = download(srv)
    assert down.ok, down.message
    assert same_list(down.items, expected_download(firmware, items))
    if firmware is AP:
        assert down.items[0].x == HOME.x and down.items[0].z == HOME.z


@pytest.mark.parametrize("firmware", [AP, PX4])
@pytest.mark.parametrize("mission_type", [1, 2])
def test_fence_and_rally_kept_apart(firmware, mission_type):
    srv = server(firmware)
    mission, other = make_items(5), make_items(4, mission_type)
    assert upload(srv, mission).ok and upload(srv, other, mission_type).ok
    down = download(srv, mission_type)
    assert down.ok and same_list(down.items, other)  # no home substitution outside the mission
    assert same_list(srv.lists[{1: "fence", 2: "rally"}[mission_type]], other)
    assert same_list(srv.lists["mission"], mission)


def test_home_not_given_downloads_what_was_uploaded():
    srv = server(AP, home=None)
    items = make_items(3)
    assert upload(srv, items).ok
    assert same_list(download(srv).items, items)


def test_empty_list_downloads_as_zero_items():
    out = download(server(AP))
    assert out.ok and out.items == ()


# -- refusals -------------------------------------------------------------------------------------

@pytest.mark.parametrize("firmware", [AP, PX4])
def test_capacity_gives_no_space(firmware):
    srv = server(firmware, capacity=5)
    out = upload(srv, make_items(6))
    assert not out.ok and out.result == R.NO_SPACE and "NO_SPACE" in out.message
    assert srv.lists["mission"] == () and not srv.busy
    assert upload(srv, make_items(5)).ok


def test_terrain_frame_refused_by_px4_only():
    items = make_items(6)
    items[4] = replace(items[4], frame=10)
    srv = server(PX4)
    out = upload(srv, items)
    assert not out.ok and out.result == R.UNSUPPORTED_FRAME
    assert "mission item 4 of 6" in out.message and "UNSUPPORTED_FRAME" in out.message
    assert upload(server(AP), items).ok
    items[4] = replace(items[4], frame=11)
    assert upload(server(AP), items).ok


@pytest.mark.parametrize("firmware", [AP, PX4])
def test_nan_param1_on_waypoint(firmware):
    items = make_items(4)
    items[2] = replace(items[2], param1=math.nan)
    out = upload(server(firmware), items)
    assert not out.ok and out.result == R.INVALID_PARAM1 and "mission item 2 of 4" in out.message


def wp(**kw):
    return MissionItem(**{"seq": 0, "frame": 3, "command": 16, "x": 1, "y": 1, "z": 10.0, **kw})


@pytest.mark.parametrize("item, ardupilot, px4", [
    (wp(), R.ACCEPTED, R.ACCEPTED),
    (wp(param4=math.nan), R.ACCEPTED, R.ACCEPTED),  # NaN yaw: keep the yaw
    (wp(param2=math.nan), R.INVALID_PARAM2, R.INVALID_PARAM2),
    (wp(param3=math.inf), R.INVALID_PARAM3, R.INVALID_PARAM3),
    (wp(x=900_000_001), R.INVALID_PARAM5_X, R.INVALID_PARAM5_X),
    (wp(x=-900_000_000), R.ACCEPTED, R.ACCEPTED),
    (wp(y=-1_800_000_001), R.INVALID_PARAM6_Y, R.INVALID_PARAM6_Y),
    (wp(z=math.nan), R.INVALID_PARAM7, R.INVALID_PARAM7),
    (wp(frame=1), R.UNSUPPORTED_FRAME, R.UNSUPPORTED_FRAME),
    (wp(frame=10), R.ACCEPTED, R.UNSUPPORTED_FRAME),
    # DO_CHANGE_SPEED (no position): PX4 takes NaN params there, ArduPilot never
    (MissionItem(seq=0, frame=2, command=178, param1=1, param2=10, param3=math.nan), R.INVALID_PARAM3, R.ACCEPTED),
    (MissionItem(seq=0, frame=2, command=20, x=2_000_000_000), R.ACCEPTED, R.ACCEPTED),  # x/y unchecked
    (MissionItem(seq=0, frame=0, command=5003, param1=50, x=1, y=1), R.ACCEPTED, R.ERROR),  # fence cmd in mission
])
def test_check_item(item, ardupilot, px4):
    assert check_item(AP, item) == ardupilot
    assert check_item(PX4, item) == px4


@pytest.mark.parametrize("firmware", [AP, PX4])
def test_refuse_hook_names_the_item(firmware):
    srv = server(firmware, refuse={3: R.INVALID_PARAM7})
    out = upload(srv, make_items(8))
    assert not out.ok and out.result == R.INVALID_PARAM7
    assert "mission item 3 of 8" in out.message and out.sent_items == 4
    assert not srv.busy and "mission item 3 of 8 refused" in srv.events[-1]


@pytest.mark.parametrize("old_n, new_n", [(10, 10), (10, 6), (2, 10)])
def test_itemwise_refused_upload_leaves_a_mix(old_n, new_n):
    # ArduPilot: COUNT truncates the list to the new count, items replace it one by one, so an
    # upload refused at item 3 leaves the first 3 new items followed by the old ones up to the count.
    old, new = make_items(old_n), make_items(new_n, salt=1000)
    srv = server(AP, storage="itemwise")
    assert upload(srv, old).ok
    srv.refuse[3] = R.ERROR
    assert not upload(srv, new).ok
    stored = srv.lists["mission"]
    assert same_list(stored[:3], new[:3])
    assert same_list(stored[3:], old[3:min(old_n, new_n)])


@pytest.mark.parametrize("firmware", [AP, PX4])
def test_atomic_refused_upload_keeps_the_old_list(firmware):
    old = make_items(10)
    srv = server(firmware, storage="atomic")
    assert upload(srv, old).ok
    srv.refuse[3] = R.ERROR
    assert not upload(srv, make_items(10, salt=1000)).ok
    assert same_list(srv.lists["mission"], old)


@pytest.mark.parametrize("storage", ["itemwise", "atomic"])
def test_power_cycle_loses_the_upload_and_keeps_what_the_storage_kept(storage):
    old, new = make_items(10), make_items(6, salt=1000)
    srv = server(AP, storage=storage)
    assert upload(srv, old).ok
    srv.current = 8
    to = Address(1, 1, 255, 190)
    assert srv.receive(MissionCount(GCS, 6), 0.0) == [MissionRequestInt(to, 0, 0)]
    for i in range(3):
        assert srv.receive(MissionItemInt(GCS, new[i]), 0.1 * i) == [MissionRequestInt(to, i + 1, 0)]
    srv.power_cycle()
    kept = new[:3] + old[3:6] if storage == "itemwise" else old  # itemwise: COUNT cut the list to 6
    assert not srv.busy and srv.deadline_s is None and srv.current == 0
    assert same_list(srv.lists["mission"], kept)
    assert srv.events[-1] == (f"mission upload of 6 items lost to a power cycle while waiting for item 3 "
                              f"({len(kept)} items stored)")
    # The station resumes the old transfer: its items belong to no upload now, so no answer, nothing stored.
    for item in new[3:]:
        assert srv.receive(MissionItemInt(GCS, item), 1.0) == []
    assert srv.poll(100.0) == []  # no re-request and no timeout ACK either
    assert same_list(srv.lists["mission"], kept)
    assert upload(srv, new).ok and same_list(srv.lists["mission"], new)  # a fresh upload works


def test_power_cycle_forgets_the_ack_to_repeat_but_keeps_the_refusals():
    items = make_items(4)
    srv = server(PX4)
    assert upload(srv, items).ok
    last, to = MissionItemInt(GCS, items[-1]), Address(1, 1, 255, 190)
    assert srv.receive(last, 1.0) == [MissionAck(to, R.ACCEPTED, 0)]  # a lost final ACK is repeated
    srv.refuse[2] = R.ERROR
    srv.power_cycle()
    assert srv.receive(last, 2.0) == []  # ...but not by a vehicle that has rebooted since
    assert same_list(srv.lists["mission"], items) and srv.events[-1] == "mission upload of 4 items accepted"
    out = upload(srv, make_items(4, salt=1))
    assert not out.ok and out.result == R.ERROR  # the fault hook outlives the reboot
    assert same_list(srv.lists["mission"], items)


def test_messages_for_another_system_ignored():
    srv = server(AP)
    to7 = Address(255, 190, 7, 1)
    for m in (MissionCount(to7, 3), MissionRequestList(to7), MissionClearAll(to7, 255),
              MissionItemInt(to7, make_items(1)[0]), MissionRequestInt(to7, 0), MissionSetCurrent(to7, 0),
              CommandLong(to7, 224, (0.0,) * 7)):
        assert srv.receive(m, 0.0) == []
    assert not srv.busy
    client = UploadClient(make_items(2), target_system=7, timing=Timing(0.1, 0.1, 1))
    run(client, srv)
    assert not client.outcome.ok and srv.lists["mission"] == ()
    # broadcast (target 0) is for us
    assert srv.receive(MissionRequestList(Address(255, 190, 0, 0)), 0.0) == [
        MissionCount(Address(1, 1, 255, 190), 0, 0)]


def test_replies_are_addressed_to_the_station_that_spoke():
    srv = server(AP, system_id=3, component_id=7)
    out = srv.receive(MissionCount(Address(250, 42, 3, 7), 2), 0.0)
    assert out == [MissionRequestInt(Address(3, 7, 250, 42), 0, 0)]
    assert srv.receive(Heartbeat(Address(250, 42), 6, 8), 0.0) == []
    assert srv.receive(MissionCount(Address(3, 7, 0, 0), 2), 0.0) == []  # our own echo


# -- protocol details -----------------------------------------------------------------------------

def test_second_station_denied_during_upload():
    srv = server(AP)
    assert isinstance(srv.receive(MissionCount(GCS, 3), 0.0)[0], MissionRequestInt)
    assert srv.receive(MissionCount(GCS2, 5), 0.1) == [MissionAck(Address(1, 1, 254, 190), R.DENIED, 0)]
    assert srv.receive(MissionCount(GCS, 2, 1), 0.1)[0].result == R.DENIED  # another type, one at a time
    item = make_items(1)[0]
    assert srv.receive(MissionItemInt(GCS2, item), 0.2)[0].result == R.DENIED
    assert srv.receive(MissionItemInt(GCS, item), 0.2) == [MissionRequestInt(Address(1, 1, 255, 190), 1, 0)]


def test_count_zero_clears():
    srv = server(PX4, initial={0: make_items(4)})
    assert srv.receive(MissionCount(GCS, 0), 0.0) == [MissionAck(Address(1, 1, 255, 190), R.ACCEPTED, 0)]
    assert srv.lists["mission"] == () and not srv.busy


@pytest.mark.parametrize("firmware, retry_s, give_up_s", [(AP, 1.0, 8.0), (PX4, 0.25, 5.0)])
def test_rerequest_then_give_up(firmware, retry_s, give_up_s):
    srv = server(firmware)
    srv.receive(MissionCount(GCS, 3), 0.0)
    assert srv.receive(MissionItemInt(GCS, make_items(1)[0]), 1.0)  # progress at t = 1
    polls = []
    while srv.busy:
        t = srv.deadline_s
        polls.append((t, srv.poll(t)))
    times = [t for t, _ in polls]
    assert times[0] == pytest.approx(1.0 + retry_s) and times[-1] == pytest.approx(1.0 + give_up_s)
    assert all(out == [MissionRequestInt(Address(1, 1, 255, 190), 1, 0)] for _, out in polls[:-1])
    last = polls[-1][1]
    assert last[0] == MissionAck(Address(1, 1, 255, 190), R.OPERATION_CANCELLED, 0)
    assert isinstance(last[1], StatusText) and "timeout" in last[1].text
    assert srv.deadline_s is None and "timed out" in srv.events[-1]


def test_timing_given():
    srv = server(AP, timing=Timing(timeout_s=1.5, item_timeout_s=0.5, retries=2))
    srv.receive(MissionCount(GCS, 3), 0.0)
    assert srv.deadline_s == 0.5
    assert srv.poll(0.4) == [] and len(srv.poll(0.5)) == 1 and srv.poll(1.0)
    assert srv.poll(1.5)[0].result == R.OPERATION_CANCELLED


@pytest.mark.parametrize("firmware", [AP, PX4])
def test_out_of_order_item(firmware):
    srv = server(firmware, request_kind="legacy")
    items = make_items(3)
    srv.receive(MissionCount(GCS, 3), 0.0)
    out = srv.receive(MissionItemInt(GCS, items[1]), 0.1)
    assert out == ([MissionAck(Address(1, 1, 255, 190), R.INVALID_SEQUENCE, 0)] if firmware is AP else [])
    assert srv.busy
    for i, item in enumerate(items):
        out = srv.receive(MissionItemInt(GCS, item), 0.2)
    assert out[0].result == R.ACCEPTED
    # a repeat of the last item (our ACK was lost) is acked again; other strays get nothing
    assert srv.receive(MissionItemInt(GCS, items[2]), 0.3)[0].result == R.ACCEPTED
    assert srv.receive(MissionItemInt(GCS, items[1]), 0.3) == []


def test_station_cancel_ends_the_upload():
    srv = server(PX4)
    srv.receive(MissionCount(GCS, 3), 0.0)
    assert srv.receive(MissionAck(GCS, R.ACCEPTED), 0.1) == [] and srv.busy  # a stray download ACK
    srv.receive(MissionAck(GCS, R.OPERATION_CANCELLED), 0.1)
    assert not srv.busy and "cancelled" in srv.events[-1]


def test_download_details():
    srv = server(AP, initial={0: make_items(3)})
    to = Address(1, 1, 255, 190)
    assert srv.receive(MissionRequestList(GCS), 0.0) == [MissionCount(to, 3, 0)]
    first = srv.receive(MissionRequest(GCS, 0), 0.0)
    assert first == srv.receive(MissionRequestInt(GCS, 0), 0.0) == [MissionItemInt(to, replace(HOME, current=1))]
    assert srv.receive(MissionRequestInt(GCS, 3), 0.0) == [MissionAck(to, R.INVALID_SEQUENCE, 0)]
    assert srv.receive(MissionRequestList(GCS, 9), 0.0) == [MissionAck(to, R.UNSUPPORTED, 9)]
    srv.receive(MissionCount(GCS, 2), 0.0)
    assert srv.receive(MissionRequestList(GCS), 0.0) == [MissionAck(to, R.DENIED, 0)]
    assert srv.receive(MissionRequestList(GCS, 1), 0.0) == [MissionCount(to, 0, 1)]


# -- a bad link -----------------------------------------------------------------------------------

# The clients get 10 retries: with the spec's 5, a 20 % lossy link loses about 1 item request in
# 450 for good (0.36 ** 6), which is the client's limit, not the server's.
LOSSY_TIMING = Timing(retries=10)


@pytest.mark.parametrize("seed", range(30))
def test_lossy_link_still_verifies(seed):
    firmware = (AP, PX4)[seed % 2]
    request_kind = ("int", "legacy")[seed // 2 % 2]
    storage = ("itemwise", "atomic")[seed // 4 % 2]
    srv = server(firmware, request_kind=request_kind, storage=storage)
    items = make_items(30 + seed)
    link = Link(seed, loss=0.2, dup=0.1, max_delay_s=0.2)
    up = upload(srv, items, link=link, timing=LOSSY_TIMING)
    assert up.ok, up.message
    assert same_list(srv.lists["mission"], items)
    down = download(srv, link=link, timing=LOSSY_TIMING)
    assert down.ok, down.message
    assert same_list(down.items, expected_download(firmware, items))
    assert len(link.sent) > 4 * len(items) + 8  # more than a clean run: retries happened


# -- clear and set current ------------------------------------------------------------------------

@pytest.mark.parametrize("firmware", [AP, PX4])
@pytest.mark.parametrize("mission_type", [0, 1, 2, 255])
def test_clear(firmware, mission_type):
    lists = {t: make_items(3, t) for t in (0, 1, 2)}
    srv = server(firmware, initial=lists)
    srv.current = 2
    client = ClearClient(mission_type=mission_type)
    run(client, srv)
    assert client.outcome.ok, client.outcome.message
    for t, name in ((0, "mission"), (1, "fence"), (2, "rally")):
        cleared = mission_type in (t, 255)
        assert (srv.lists[name] == ()) == cleared
    assert srv.current == (0 if mission_type in (0, 255) else 2)


def test_clear_during_upload():
    to = Address(1, 1, 255, 190)
    for firmware, answer in ((AP, [MissionAck(to, R.ERROR, 255)]), (PX4, None)):
        srv = server(firmware, initial={0: make_items(3), 1: make_items(2, 1)})
        srv.receive(MissionCount(GCS, 5), 0.0)
        out = srv.receive(MissionClearAll(GCS, 255), 0.1)
        if answer is None:
            assert len(out) == 1 and isinstance(out[0], StatusText) and "Busy" in out[0].text
        else:
            assert out == answer
        assert len(srv.lists["mission"]) == 3 and len(srv.lists["fence"]) == 2
        assert srv.receive(MissionClearAll(GCS, 2), 0.1) == [MissionAck(to, R.ACCEPTED, 2)]  # another type
    client = ClearClient(timing=Timing(0.2, 0.2, 1))
    srv = server(AP)
    srv.receive(MissionCount(GCS, 5), 0.0)
    run(client, srv)
    assert not client.outcome.ok and client.outcome.result == R.ERROR


@pytest.mark.parametrize("firmware", [AP, PX4])
def test_set_current(firmware):
    srv = server(firmware, initial={0: make_items(10)})
    client = SetCurrentClient(4)
    run(client, srv)
    assert client.outcome.ok and srv.current == 4
    cur = srv.current_message()
    assert (cur.seq, cur.total) == (4, 9 if firmware is AP else 10)
    assert cur.addr == Address(1, 1) and cur.mission_state == 2
    down = download(srv)
    assert [i.current for i in down.items] == [int(i == 4) for i in range(10)]
    bad = SetCurrentClient(10)
    run(bad, srv)
    assert not bad.outcome.ok and "DENIED" in bad.outcome.message and srv.current == 4
    keep = SetCurrentClient(-1)
    run(keep, srv)
    assert keep.outcome.ok and srv.current == 4
    to = Address(1, 1, 255, 190)
    out = srv.receive(MissionSetCurrent(GCS, 7), 0.0)
    assert out == [MissionCurrent(to, 7, cur.total, 2)] and srv.current == 7
    assert isinstance(srv.receive(MissionSetCurrent(GCS, 99), 0.0)[0], StatusText)
    assert srv.receive(CommandLong(GCS, 400, (1.0,) + (0.0,) * 6), 0.0) == []  # not ours to answer
    out = srv.receive(CommandLong(GCS, 224, (math.nan,) + (0.0,) * 6), 0.0)
    assert out[0] == CommandAck(to, 224, 2)


def test_current_message_of_an_empty_vehicle_and_reset_on_shorter_upload():
    srv = server(AP, initial={0: make_items(10)})
    srv.current = 8
    assert upload(srv, make_items(5)).ok and srv.current == 0
    assert server(PX4).current_message() == MissionCurrent(Address(1, 1), 0, 0, 1)


def test_bad_arguments():
    with pytest.raises(ValueError):
        VehicleMissionServer(firmware=AP, request_kind="float")
    with pytest.raises(ValueError):
        VehicleMissionServer(firmware=AP, storage="bank")
    with pytest.raises(ValueError):
        VehicleMissionServer(firmware=AP, capacity=-1)
    assert VehicleMissionServer(firmware=AP).storage == "itemwise"
    assert VehicleMissionServer(firmware=PX4).storage == "atomic"
