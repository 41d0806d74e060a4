"""Vehicles shared by the CLI tests."""

import pytest


@pytest.fixture
def generic_vehicle():
    """MAVSDK acting as the autopilot (its heartbeat says GENERIC); (conn, lists it received)."""
    pytest.importorskip("mavsdk")
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw_server import MissionRawServer

    from uavpath_mission.sim.ports import free_udp_port

    port, received = free_udp_port(), []
    ap = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    try:
        ap.add_any_connection(f"udpin://127.0.0.1:{port}")
        server = MissionRawServer(ap.server_component(0))
        server.subscribe_incoming_mission(lambda result, plan, _: received.append(len(plan.mission_items)))
        yield f"udpout:127.0.0.1:{port}", received
    finally:
        ap.destroy()
