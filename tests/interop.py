"""What the interoperability tests share: the real fixture files and MAVSDK on loopback."""

import contextlib
import os
from pathlib import Path

from uavpath_mission.sim.ports import free_udp_port


def _shared_fixtures() -> Path:
    """``../shared/fixtures`` beside the repository (or ``$UAVPATH_SHARED_FIXTURES``)."""
    candidates = [os.environ.get("UAVPATH_SHARED_FIXTURES"),
                  Path(__file__).resolve().parents[1].parent / "shared" / "fixtures",
                  "/work/shared/fixtures"]
    for c in candidates:
        if c and Path(c).is_dir():
            return Path(c)
    raise RuntimeError("the interoperability fixtures are missing: set UAVPATH_SHARED_FIXTURES "
                       "to the folder holding qgc/ and mavsdk/ (../shared/fixtures)")


FIXTURES = _shared_fixtures()


@contextlib.contextmanager
def mavsdk_mission_raw():
    """MAVSDK's MissionRaw plugin on a GENERIC autopilot over 127.0.0.1: its file importers.

    A GROUND_STATION Mavsdk talks to an AUTOPILOT one on a free loopback port; MAVSDK then
    returns a file's items as they are (no home item is added for a GENERIC autopilot).
    """
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw import MissionRaw

    port = free_udp_port()
    ap = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    gcs = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    mr = None
    try:
        ap.add_any_connection(f"udpin://127.0.0.1:{port}")
        gcs.add_any_connection(f"udpout://127.0.0.1:{port}")
        system = gcs.first_autopilot(10.0)
        assert system is not None, "MAVSDK saw no autopilot on 127.0.0.1"
        mr = MissionRaw(system)
        yield mr
    finally:
        if mr is not None:
            mr.destroy()
        gcs.destroy()
        ap.destroy()
