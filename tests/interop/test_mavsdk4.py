"""MAVSDK-Python 4.1.0 (native binding, bundled libcmavsdk, no mavsdk_server) against auv-sitl +
auvspeed run: the same mission flow as test_mavsdk3.py with the 4.x API. Runs in the second venv
(.venv/interop-mavsdk4): 3.x and 4.x are both the PyPI package `mavsdk`."""

import asyncio
import math

import pytest

mavsdk = pytest.importorskip("mavsdk")
try:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.param import ProtocolVersion
except ImportError:
    pytest.skip("this venv has MAVSDK 3.x (gRPC API); see test_mavsdk3.py", allow_module_level=True)

from conftest import Tap, check_companion_flew, free_port, table1_points  # noqa: E402

WALL = 60.0


def mission_items():
    items = []
    for i, (lat, lon, alt) in enumerate(table1_points()):
        items.append(MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=alt,
                                 speed_m_s=2.0 if i == 0 else float("nan"), is_fly_through=True,
                                 acceptance_radius_m=15.0, yaw_deg=float("nan")))
    return items


async def first(gen, pred=lambda x: True, timeout=WALL, what="a value"):
    async def go():
        async for x in gen:
            if pred(x):
                return x
    try:
        return await asyncio.wait_for(go(), timeout)
    except asyncio.TimeoutError:
        pytest.fail(f"MAVSDK 4: want {what} within {timeout} s wall, got none")
    finally:
        await gen.aclose()


async def flow(vport, tap):
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{vport}")
        system = await sdk.first_autopilot(timeout_s=10.0)
        assert system is not None, "want an autopilot (compid 1) within 10 s wall, got none"
        telemetry, action, mission, param = TelemetryAsync(system), ActionAsync(system), MissionAsync(system), ParamAsync(system)
        h = await first(telemetry.subscribe_health(), lambda h: h.is_global_position_ok and h.is_home_position_ok,
                        what="health: global position and home ok")
        assert h.is_armable, f"health: {h}"
        pos = await first(telemetry.subscribe_position(), what="a position")
        assert abs(pos.latitude_deg - 36.8) < 0.5 and abs(pos.longitude_deg + 121.9) < 0.5, f"position {pos}"
        att = await first(telemetry.subscribe_attitude_euler(), what="an attitude")
        assert all(math.isfinite(v) for v in (att.roll_deg, att.pitch_deg, att.yaw_deg)), f"attitude {att}"

        v = await param.get_param_float("CRUISE_SPEED")
        assert 0.5 <= v <= 4, f"want CRUISE_SPEED in [0.5, 4] m/s, got {v}"
        await param.set_param_float("CRUISE_SPEED", 1.8)
        assert await param.get_param_float("CRUISE_SPEED") == pytest.approx(1.8, abs=1e-6)

        items = mission_items()
        await mission.set_return_to_launch_after_mission(False)
        await mission.upload_mission(MissionPlan(items))
        down = await mission.download_mission()
        assert len(down.mission_items) == len(items), f"want {len(items)} items back, got {len(down.mission_items)}"
        for a, b in zip(items, down.mission_items):
            assert abs(a.latitude_deg - b.latitude_deg) <= 1e-7 and abs(a.longitude_deg - b.longitude_deg) <= 1e-7, \
                f"want {a.latitude_deg},{a.longitude_deg} (± 1e-7°), got {b.latitude_deg},{b.longitude_deg}"
        await action.arm()
        await first(telemetry.subscribe_armed(), lambda a: a, timeout=5, what="armed")
        mark = tap.mark()
        # Subscribe before the command: MAVSDK reports the mode of each heartbeat that arrives after
        # the subscription, and the vehicle announces the change with a heartbeat at once.
        in_mission = asyncio.ensure_future(
            first(telemetry.subscribe_flight_mode(), lambda m: m.name == "MISSION", timeout=5, what="flight mode MISSION"))
        await asyncio.sleep(0)
        await mission.start_mission()
        await in_mission
        await first(mission.subscribe_mission_progress(), lambda p: p.total == 16 and p.current == 16,
                    what="mission_progress 16/16")
        assert await mission.is_mission_finished()

        # The companion's parameters: select_component raises ParamError UNKNOWN but takes effect
        # (docs/mavlink.md §3).
        try:
            await param.select_component(191, ProtocolVersion.V1)
        except Exception as e:  # noqa: BLE001 - the documented 4.1.0 bug
            assert "UNKNOWN" in str(e).upper() or "Unknown" in str(e), f"unexpected select_component error {e!r}"
        sp = await param.get_param_float("SPD_CRUISE")
        assert sp == pytest.approx(2.0), f"want SPD_CRUISE 2.0 from 191, got {sp}"
        await param.set_param_float("SPD_CRUISE", 2.2)
        assert await param.get_param_float("SPD_CRUISE") == pytest.approx(2.2, abs=1e-6)
        return mark


def test_mavsdk4_table1_and_params(procs):
    vport, tport, cport = free_port(), free_port(), free_port()
    # Lockstep: the companion flies the mission (see test_mavsdk3.py for why not --speedup max alone).
    sitl = procs.sitl([f"udpout:127.0.0.1:{vport}", f"udpout:127.0.0.1:{tport}", f"udpin:127.0.0.1:{cport}"], speedup="max",
               lockstep=True)
    # SPD_NVF_HZ: the companion's estimates are on vehicle time; at the ~400x of lockstep its default 5 Hz is
    # ~16 000 NAMED_VALUE_FLOAT per wall second on each ground link, more than the Python tap reads without
    # the kernel dropping datagrams (it lost MISSION_ITEM_REACHED). The suite does not read them.
    procs.companion(f"udpout:127.0.0.1:{cport}", lockstep=True, params={"SPD_NVF_HZ": 0.1})
    tap = Tap(tport)
    try:
        mark = asyncio.run(asyncio.wait_for(flow(vport, tap), 180))
        tap.check_mission_done(mark, 16)
        check_companion_flew(sitl.log())
    finally:
        tap.close()
