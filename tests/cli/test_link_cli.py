"""``show``, ``upload``, ``download`` and ``sim`` as a user runs them: real files, the real mock
vehicle on 127.0.0.1 UDP, one line and the right exit code for every refusal."""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass
from pathlib import Path

import pytest

from uavpath_mission.cli.main import main
from uavpath_mission.geo.frames import Home
from uavpath_mission.mission import qgc_plan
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

