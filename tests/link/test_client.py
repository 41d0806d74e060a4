"""The GCS mission clients against a scripted vehicle over a lossy in-memory link, in fake time."""

from __future__ import annotations

import heapq
import random

import pytest
from fake_vehicle import FakeVehicle, Loopback, make_items

from uavpath_mission.link.client import (
    LIVE_ITEM_TRY_FACTOR,
    ClearClient,
    DownloadClient,
    HomeClient,
    SetCurrentClient,
    UploadClient,
    home_wait_s,
)
from uavpath_mission.link.machine import Timing
from uavpath_mission.link.messages import (
    Address,
    CommandAck,
    Heartbeat,
    HomePosition,
    MissionAck,
    MissionCount,
    MissionCurrent,
    MissionItemInt,
    MissionRequest,
    MissionRequestInt,
    MissionResult,
)

R = MissionResult
GCS = (255, 190)
VEH = (1, 1)


def same_list(a, b) -> bool:
    return len(a) == len(b) and all(x.same_as(y) for x, y in zip(a, b))


def run(client, vehicle, link=None, t_max=2000.0):
    """Advance fake time to the next deadline or delivery until the client is done; return the time."""
    link = link or Loopback()
    now = 0.0
    link.send(client.start(now), "vehicle", now)
    for _ in range(1_000_000):
        if client.done:
            return now
        times = [t for t in (client.deadline_s, vehicle.deadline_s, link.next_time()) if t is not None]
        assert times, "stalled: nobody waits for anything and the client is not done"
        now = max(now, min(times))
        assert now <= t_max, f"not done after {t_max} s of fake time"
        for to, m in link.due(now):
            if to == "vehicle":
                link.send(vehicle.receive(m, now), "gcs", now)
            else:
                link.send(client.receive(m, now), "vehicle", now)
        if client.deadline_s is not None and now >= client.deadline_s:
            link.send(client.poll(now), "vehicle", now)
        if vehicle.deadline_s is not None and now >= vehicle.deadline_s:
            link.send(vehicle.poll(now), "gcs", now)
    raise AssertionError("too many steps")


def upload(items, vehicle, link=None, mission_type=0, timing=None, t_max=2000.0):
    client = UploadClient(items, mission_type=mission_type, timing=timing)
    return client, run(client, vehicle, link, t_max)


def download(vehicle, link=None, mission_type=0, timing=None, t_max=2000.0):
    client = DownloadClient(mission_type=mission_type, timing=timing)
    return client, run(client, vehicle, link, t_max)


# -- clean transfers ------------------------------------------------------------------------------

@pytest.mark.parametrize("n", [1, 10, 300])
@pytest.mark.parametrize("legacy", [False, True])
@pytest.mark.parametrize("atomic", [False, True])
def test_clean_upload(n, legacy, atomic):
    items = make_items(n)
    vehicle = FakeVehicle(legacy=legacy, atomic=atomic)
    client, _ = upload(items, vehicle)
    assert client.outcome.ok, client.outcome.message
    assert client.outcome.message == f"uploaded {n} mission items"
    assert client.outcome.sent_items == n and client.outcome.result == 0
    assert same_list(vehicle.store[0], items)


@pytest.mark.parametrize("n", [0, 1, 10, 300])
def test_clean_download(n):
    items = make_items(n)
    client, _ = download(FakeVehicle(stored={0: items}))
    assert client.outcome.ok, client.outcome.message
    assert client.outcome.items == tuple(items)


@pytest.mark.parametrize("mission_type", [1, 2])
def test_fence_and_rally_round_trip(mission_type):
    items = make_items(7, mission_type)
    vehicle = FakeVehicle(stored={0: make_items(3)})
    client, _ = upload(items, vehicle, mission_type=mission_type)
    assert client.outcome.ok and client.outcome.message == f"uploaded 7 {'fence' if mission_type == 1 else 'rally'} items"
    assert len(vehicle.store[0]) == 3  # the mission is untouched
    back, _ = download(vehicle, mission_type=mission_type)
    assert back.outcome.ok and same_list(back.outcome.items, items)
    assert all(i.mission_type == mission_type for i in back.outcome.items)


def test_constructor_checks():
    with pytest.raises(ValueError, match="empty"):
        UploadClient([])
    with pytest.raises(ValueError, match="seq"):
        UploadClient([make_items(2)[1]])
    with pytest.raises(ValueError, match="mission_type"):
        UploadClient(make_items(2), mission_type=1)
    with pytest.raises(ValueError):
        SetCurrentClient(-2)


# -- the upload, message by message --------------------------------------------------------------

def vmsg(cls, *args, src=1, target=255, **kw):
    return cls(Address(src, 1, target, 190), *args, **kw)


def test_upload_answers_out_of_order_and_repeated_requests():
    items = make_items(3)
    client = UploadClient(items)
    (count,) = client.start(0.0)
    assert isinstance(count, MissionCount) and count.count == 3 and count.addr == Address(255, 190, 1, 1)
    for i, seq in enumerate([1, 0, 0, 2, 1, 2]):
        cls = MissionRequest if i % 2 else MissionRequestInt
        (reply,) = client.receive(vmsg(cls, seq), 0.1 * i)
        assert isinstance(reply, MissionItemInt) and reply.item == items[seq]
        assert reply.addr.target_system == 1 and reply.addr.target_component == 1
    assert client.receive(vmsg(MissionRequestInt, 3), 1.0) == []  # past the end: nothing
    assert not client.done
    assert client.receive(vmsg(MissionAck, R.INVALID_SEQUENCE), 1.0) == [] and not client.done
    client.receive(vmsg(MissionAck, R.ACCEPTED), 1.1)
    assert client.outcome.ok and client.outcome.sent_items == 3


def test_upload_ignores_other_systems_and_other_mission_types():
    client = UploadClient(make_items(2))
    client.start(0.0)
    for m in [vmsg(MissionRequestInt, 0, src=2), vmsg(MissionAck, R.ERROR, src=2), vmsg(MissionAck, R.ERROR, target=254),
              vmsg(MissionRequestInt, 0, mission_type=1), vmsg(MissionAck, R.ERROR, mission_type=2)]:
        assert client.receive(m, 0.1) == []
    assert not client.done and client.deadline_s == pytest.approx(1.5)


@pytest.mark.parametrize("atomic", [False, True])
def test_early_ack_is_never_success(atomic):
    client, _ = upload(make_items(10), FakeVehicle(early_ack_after=4, atomic=atomic))
    assert not client.outcome.ok
    assert client.outcome.message == "vehicle acked the upload after only 4 of 10 mission items"
    assert client.outcome.sent_items == 4


def test_early_ack_before_any_request():
    client = UploadClient(make_items(3))
    client.start(0.0)
    client.receive(vmsg(MissionAck, R.ACCEPTED), 0.1)
    assert not client.outcome.ok and "only 0 of 3" in client.outcome.message


@pytest.mark.parametrize("legacy", [False, True])
def test_nack_names_the_item_and_the_reason(legacy):
    client, _ = upload(make_items(12), FakeVehicle(refuse_at=(7, R.INVALID_PARAM7), legacy=legacy))
    assert not client.outcome.ok and client.outcome.result == R.INVALID_PARAM7
    assert client.outcome.message == ("vehicle refused the upload at mission item 7 of 12: "
                                      "INVALID_PARAM7 (z (param7, altitude) is invalid)")


def test_nack_of_the_count():
    client = UploadClient(make_items(3))
    client.start(0.0)
    client.receive(vmsg(MissionAck, R.NO_SPACE), 0.1)
    assert not client.outcome.ok and "before requesting any" in client.outcome.message and "NO_SPACE" in client.outcome.message


def test_silence_fails_after_retries_in_exact_fake_time():
    timing = Timing(timeout_s=1.5, retries=5)
    client, t = upload(make_items(5), FakeVehicle(silent=True), timing=timing)
    assert not client.outcome.ok and t == pytest.approx(6 * 1.5)
    assert client.outcome.message.startswith("no answer from the vehicle after 6 tries while waiting for a request")
    client, t = download(FakeVehicle(silent=True), timing=Timing(timeout_s=0.5, retries=3))
    assert not client.outcome.ok and t == pytest.approx(4 * 0.5) and "MISSION_COUNT" in client.outcome.message


def test_upload_resends_count_then_the_last_item():
    client = UploadClient(make_items(3), timing=Timing(timeout_s=1.0, retries=2))
    client.start(0.0)
    assert client.poll(0.5) == []  # before the deadline
    assert isinstance(client.poll(1.0)[0], MissionCount)
    client.receive(vmsg(MissionRequestInt, 1), 1.5)
    (again,) = client.poll(2.5)
    assert isinstance(again, MissionItemInt) and again.item.seq == 1
    client.poll(3.5)
    (cancel,) = client.poll(4.5)
    assert isinstance(cancel, MissionAck) and cancel.result == R.OPERATION_CANCELLED
    assert not client.outcome.ok and "after mission item 1 of 3" in client.outcome.message
    assert client.outcome.sent_items == 1


def test_download_stops_when_the_vehicle_goes_quiet_and_cancels():
    client = DownloadClient(timing=Timing(item_timeout_s=0.25, retries=2))
    client.start(0.0)
    (req,) = client.receive(vmsg(MissionCount, 3), 0.1)
    assert isinstance(req, MissionRequestInt) and req.seq == 0
    client.receive(vmsg(MissionItemInt, make_items(3)[0]), 0.2)
    client.receive(vmsg(MissionItemInt, make_items(3)[2]), 0.2)  # out of order: ignored
    assert [m.seq for m in client.poll(0.45)] == [1]
    # Silent since 0.2 s: given up at the first timeout after 3 tries and timeout_s + 3 x 0.25 s
    # of silence, 2.45 s.
    now, out = 0.45, []
    while not client.done:
        now = client.deadline_s
        out = client.poll(now)
    assert 2.45 - 1e-9 <= now <= 2.70 + 1e-9
    (cancel,) = out
    assert isinstance(cancel, MissionAck) and cancel.result == R.OPERATION_CANCELLED
    tries = int(client.outcome.message.split(" after ")[1].split()[0])
    assert client.outcome.message == f"no answer from the vehicle after {tries} tries while waiting for mission item 1 of 3"


def test_download_keeps_asking_a_vehicle_it_still_hears():
    """A lossy link, not a dead one: the heartbeats come, the item does not. More tries, then a cancel."""
    timing = Timing(item_timeout_s=0.25, retries=2)
    client = DownloadClient(timing=timing)
    client.start(0.0)
    client.receive(vmsg(MissionCount, 3), 0.1)
    asked = []
    while not client.done:
        now = client.deadline_s
        client.receive(Heartbeat(Address(*VEH), 2, 3), now - 0.01)
        asked += [m.seq for m in client.poll(now) if isinstance(m, MissionRequestInt)]
    assert asked == [0] * (LIVE_ITEM_TRY_FACTOR * 3 - 1)  # the first request came with the COUNT
    assert client.outcome.message == (f"no answer from the vehicle after {LIVE_ITEM_TRY_FACTOR * 3} tries "
                                      "while waiting for mission item 0 of 3")


def test_download_error_ack_and_other_systems():
    client = DownloadClient()
    client.start(0.0)
    assert client.receive(vmsg(MissionCount, 99, src=2), 0.1) == []
    assert client.receive(vmsg(MissionCount, 99, mission_type=1), 0.1) == []
    client.receive(vmsg(MissionCount, 2), 0.1)
    client.receive(vmsg(MissionAck, R.DENIED), 0.2)
    assert not client.outcome.ok and "mission item 0 of 2" in client.outcome.message and "DENIED" in client.outcome.message


def test_impostor_on_the_link_is_ignored():
    items = make_items(10)
    vehicle = FakeVehicle()
    link = Loopback()
    for t, m in [(0.005, vmsg(MissionAck, R.ACCEPTED, src=2)), (0.02, vmsg(MissionRequestInt, 20, src=2)),
                 (0.03, vmsg(MissionAck, R.ERROR, src=1, target=254)), (0.04, vmsg(MissionAck, R.DENIED, src=2))]:
        heapq.heappush(link.queue, (t, next(link.counter), "gcs", m))
    client, _ = upload(items, vehicle, link)
    assert client.outcome.ok and same_list(vehicle.store[0], items)
    # and the vehicle of system 2 never hears us
    other = FakeVehicle(sysid=2)
    client, _ = upload(items, other, timing=Timing(timeout_s=0.1, retries=1))
    assert not client.outcome.ok and other.store[0] == []


# -- lossy links ---------------------------------------------------------------------------------

def lossy(seed, loss, dup=0.1):
    return Loopback(random.Random(seed), loss=loss, dup=dup, delay=(0.005, 0.08))


@pytest.mark.parametrize("seed", range(50))
def test_upload_and_download_survive_20_percent_loss(seed):
    items = make_items(10)
    rng = random.Random(1000 + seed)
    vehicle = FakeVehicle(legacy=rng.random() < 0.5, atomic=rng.random() < 0.5,
                          stored={0: make_items(4)})
    client, _ = upload(items, vehicle, lossy(seed, 0.2))
    assert client.outcome.ok, client.outcome.message
    assert same_list(vehicle.store[0], items)
    back, _ = download(vehicle, lossy(seed + 500, 0.2))
    assert back.outcome.ok, back.outcome.message
    assert same_list(back.outcome.items, items)


@pytest.mark.parametrize("seed", range(5))
def test_a_long_list_downloads_in_one_go_through_20_percent_loss(seed):
    """1000 items at 20 % loss each way: with six tries per item one attempt would lose an item with
    a probability near 0.9 (see ``LIVE_ITEM_TRY_FACTOR``); a vehicle still heard from gets more."""
    items = make_items(1000)
    vehicle = FakeVehicle(stored={0: items}, heartbeat_s=1.0)
    back, _ = download(vehicle, lossy(seed + 900, 0.2))
    assert back.outcome.ok, back.outcome.message
    assert same_list(back.outcome.items, items)


@pytest.mark.parametrize("seed", range(40))
def test_70_percent_loss_ends_and_never_lies(seed):
    items = make_items(8)
    old = make_items(3)
    vehicle = FakeVehicle(atomic=seed % 2 == 0, legacy=seed % 3 == 0, stored={0: old})
    client, t = upload(items, vehicle, lossy(seed, 0.7), t_max=600.0)
    assert client.done and t <= 600.0
    if client.outcome.ok:
        assert same_list(vehicle.store[0], items)
    elif vehicle.atomic:
        assert vehicle.store[0] in (old, items)  # PX4 swaps all or nothing
    stored = list(vehicle.store[0])
    back, t = download(vehicle, lossy(seed + 77, 0.7), t_max=600.0)
    assert back.done
    if back.outcome.ok:
        assert back.outcome.items == tuple(stored)
    else:
        assert back.outcome.items is None


# -- clear and set current -----------------------------------------------------------------------

def test_clear():
    vehicle = FakeVehicle(stored={0: make_items(5), 1: make_items(2, 1)})
    client = ClearClient()
    run(client, vehicle)
    assert client.outcome.ok and vehicle.store[0] == [] and len(vehicle.store[1]) == 2
    client = ClearClient(mission_type=255)
    run(client, vehicle)
    assert client.outcome.ok and vehicle.store[1] == []


def test_clear_refused_and_timeout():
    client = ClearClient()
    run(client, FakeVehicle(refuse_clear=R.ERROR))
    assert not client.outcome.ok and client.outcome.message == \
        "vehicle refused to clear its mission items: ERROR (generic error)"
    client = ClearClient(timing=Timing(timeout_s=1.0, retries=2))
    t = run(client, FakeVehicle(silent=True))
    assert not client.outcome.ok and t == pytest.approx(3.0) and "MISSION_CLEAR_ALL" in client.outcome.message


@pytest.mark.parametrize("seed", range(10))
def test_clear_over_a_lossy_link(seed):
    vehicle = FakeVehicle(stored={0: make_items(5)})
    client = ClearClient()
    run(client, vehicle, lossy(seed, 0.3))
    assert client.outcome.ok and vehicle.store[0] == []


@pytest.mark.parametrize("ack_commands", [True, False])
def test_set_current(ack_commands):
    vehicle = FakeVehicle(stored={0: make_items(5)}, ack_commands=ack_commands)
    client = SetCurrentClient(3)
    run(client, vehicle)
    assert client.outcome.ok and vehicle.current == 3


def test_set_current_refused_and_timeout():
    client = SetCurrentClient(9)
    run(client, FakeVehicle(stored={0: make_items(5)}))
    assert not client.outcome.ok and client.outcome.message.endswith("FAILED")
    client = SetCurrentClient(1)
    run(client, FakeVehicle(stored={0: make_items(5)}, command_result=2))
    assert not client.outcome.ok and "DENIED" in client.outcome.message
    client = SetCurrentClient(1, timing=Timing(timeout_s=0.5, retries=4))
    t = run(client, FakeVehicle(silent=True))
    assert not client.outcome.ok and t == pytest.approx(2.5)


def test_set_current_message_details():
    client = SetCurrentClient(2, target_system=7, target_component=1)
    (cmd,) = client.start(0.0)
    assert cmd.command == 224 and cmd.params[0] == 2.0 and cmd.confirmation == 0 and cmd.addr.target_system == 7
    assert client.receive(MissionCurrent(Address(7, 1), 1), 0.1) == [] and not client.done  # another seq
    assert client.receive(CommandAck(Address(7, 1, 255, 190), 224, 5), 0.2) == [] and not client.done  # in progress
    assert client.poll(client.deadline_s)[0].confirmation == 1
    client.receive(MissionCurrent(Address(8, 1), 2), 0.3)  # another vehicle
    assert not client.done
    client.receive(MissionCurrent(Address(7, 1), 2), 0.4)
    assert client.outcome.ok


# -- home position ---------------------------------------------------------------------------------

HOME_AT = HomePosition(Address(1, 1), lat_e7=-353632610, lon_e7=1491652300, alt_mm=584_000)


def test_home_is_read_with_request_message_242():
    vehicle = FakeVehicle(home=HOME_AT, home_result=0)
    client = HomeClient()
    (cmd,) = client.start(0.0)
    assert (cmd.command, cmd.params[0], cmd.confirmation, cmd.addr.target_system) == (512, 242.0, 0, 1)
    client = HomeClient()
    t = run(client, vehicle)
    assert client.outcome.ok and client.outcome.home == HOME_AT and vehicle.home_requests == 1
    assert t == pytest.approx(0.02)  # one round trip
    assert (client.outcome.home.lat_deg, client.outcome.home.alt_amsl_m) == (-35.363261, 584.0)


def test_home_that_comes_after_the_ack_and_after_a_resend():
    # accepted at once, HOME_POSITION 0.6 s later: the ack is no reason to stop waiting or resending
    timing = Timing()
    vehicle = FakeVehicle(home=HOME_AT, home_result=0, home_delay_s=0.6)
    client = HomeClient(timing=timing)
    t = run(client, vehicle)
    assert client.outcome.ok and client.outcome.home == HOME_AT
    assert t == pytest.approx(0.01 + 0.6 + 0.01)  # asked at 0, due at the vehicle 0.6 s after it heard it
    resends = int(t / timing.item_timeout_s)  # one a timed-out try, up to the answer
    assert vehicle.home_requests == 1 + resends and resends >= 2


def test_home_request_is_timed_as_a_requested_item_not_as_a_command():
    # A vehicle that never answers (MAVSDK's autopilot server) must not cost the command timeout
    # x the retries (9 s at the defaults): the tries are item timeouts, 1.5 s in all.
    timing = Timing()
    client = HomeClient(timing=timing)
    t = run(client, FakeVehicle())
    assert not client.outcome.ok and t == pytest.approx(home_wait_s(timing))
    assert home_wait_s(timing) == pytest.approx((timing.retries + 1) * timing.item_timeout_s)
    # a home later than that is not waited for: it is not known, never made up
    late = FakeVehicle(home=HOME_AT, home_result=0, home_delay_s=home_wait_s(timing) + 0.5)
    client = HomeClient(timing=timing)
    assert run(client, late) == pytest.approx(home_wait_s(timing)) and client.outcome.home is None


def test_an_unrequested_home_position_is_taken_but_not_from_another_vehicle():
    client = HomeClient(target_system=7)
    client.start(0.0)
    assert client.receive(HomePosition(Address(8, 1), 1, 2, 3), 0.1) == [] and not client.done
    assert client.receive(CommandAck(Address(7, 1, 255, 190), 224, 3), 0.2) == [] and not client.done  # another command
    streamed = HomePosition(Address(7, 1), 473_977_000, 85_455_000, 488_123)  # PX4 streams it, no ack needed
    client.receive(streamed, 0.3)
    assert client.outcome.ok and client.outcome.home == streamed and client.deadline_s is None


def test_home_temporarily_rejected_is_asked_again():
    # MAV_RESULT_TEMPORARILY_REJECTED: "valid, but not now" (a home not set yet): try again, within the tries
    timing = Timing()
    vehicle = FakeVehicle(home=HOME_AT, home_result=(1, 1, 0))
    client = HomeClient(timing=timing)
    t = run(client, vehicle)
    assert client.outcome.ok and client.outcome.home == HOME_AT and vehicle.home_requests == 3
    assert t == pytest.approx(2 * timing.item_timeout_s + 0.02)  # two timed-out tries, then a round trip
    # rejected every time: not ok by the end of the tries, and the message says why
    client = HomeClient(timing=timing)
    t = run(client, FakeVehicle(home=HOME_AT, home_result=1))
    assert not client.outcome.ok and client.outcome.home is None and t == pytest.approx(home_wait_s(timing))
    assert client.outcome.message.endswith("(the vehicle answered TEMPORARILY_REJECTED)"), client.outcome.message


@pytest.mark.parametrize("result, name", [(3, "UNSUPPORTED"), (4, "FAILED"), (2, "DENIED"), (42, "unknown MAV_RESULT 42")])
def test_home_refused_ends_at_once_without_a_home(result, name):
    vehicle = FakeVehicle(home=HOME_AT, home_result=result)
    client = HomeClient()
    t = run(client, vehicle)
    assert not client.outcome.ok and client.outcome.home is None and t == pytest.approx(0.02)
    assert client.outcome.message.endswith(f"(REQUEST_MESSAGE 242): {name}"), client.outcome.message


@pytest.mark.parametrize("vehicle", [FakeVehicle(), FakeVehicle(home_result=0)], ids=["silent", "acks-but-no-home"])
def test_home_not_sent_ends_not_ok_after_the_retries(vehicle):
    timing = Timing(timeout_s=0.5, item_timeout_s=0.3, retries=3)
    client = HomeClient(timing=timing)
    t = run(client, vehicle)
    assert not client.outcome.ok and client.outcome.home is None
    assert t == pytest.approx(4 * 0.3) and vehicle.home_requests == 4  # 1 + 3 retries, each an item timeout
    assert client.outcome.message == ("no answer from the vehicle after 4 tries while waiting for HOME_POSITION "
                                      "after REQUEST_MESSAGE 242")


@pytest.mark.parametrize("seed", range(10))
def test_home_over_a_lossy_link(seed):
    vehicle = FakeVehicle(home=HOME_AT, home_result=0)
    client = HomeClient()
    run(client, vehicle, lossy(seed, 0.3))
    assert client.outcome.ok and client.outcome.home == HOME_AT
