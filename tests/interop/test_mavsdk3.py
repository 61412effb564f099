"""MAVSDK-Python 3.17.4 (gRPC API, bundled mavsdk_server) against auv-sitl + auvspeed run: what the
usual MAVSDK examples do (docs/mavlink.md §3). Everything a MAVSDK script waits on is wall time
(3 s heartbeat timeout, 0.5 s command timeouts): the vehicle's heartbeats are on wall time.

Vehicle and companion run in lockstep. Free-running at --speedup max the companion cannot keep up
(its setpoints arrive every few hundred simulated seconds, so the vehicle flies on its own speed
control) and the whole Table 1 mission takes about half a wall second: the heartbeat announcing MISSION
came before a flight-mode subscription made after start_mission() existed, and the next one (1 Hz of
wall time) already said HOLD, so the wait for MISSION failed whenever the machine was fast. In
lockstep the companion has the speed authority and the mission takes seconds of wall time; the
subscription is also made before the command. The mission's simulated duration and the companion's
authority are checked through a pymavlink tap on a second vehicle link."""

import asyncio
import math

import pytest

mavsdk = pytest.importorskip("mavsdk")
if not hasattr(mavsdk, "System"):
    pytest.skip("this venv has MAVSDK 4.x (native API); see test_mavsdk4.py", allow_module_level=True)

from mavsdk import System  # noqa: E402
from mavsdk.mission import MissionItem, MissionPlan  # noqa: E402
from mavsdk.param import ProtocolVersion  # noqa: E402

from conftest import Tap, check_companion_flew, free_port, table1_points  # noqa: E402

WALL = 60.0  # safety net per wait; the vehicle answers in milliseconds


def mission_items():
    """Table 1 as MissionItems: fly-through, 15 m acceptance (WP_RADIUS_M), a cruise speed on the
    first item (so MAVSDK inserts a DO_CHANGE_SPEED item with z = NaN: 17 MAVLink items for 16)."""
    items = []
    for i, (lat, lon, alt) in enumerate(table1_points()):
        items.append(MissionItem(lat, lon, alt, 2.0 if i == 0 else float("nan"), True, float("nan"), float("nan"),
                                 MissionItem.CameraAction.NONE, float("nan"), float("nan"), 15.0, float("nan"),
                                 float("nan"), MissionItem.VehicleAction.NONE))
    return items


async def first(aiter, pred=lambda x: True, timeout=WALL, what="a value"):
    async def go():
        async for x in aiter:
            if pred(x):
                return x
    try:
        return await asyncio.wait_for(go(), timeout)
    except asyncio.TimeoutError:
        pytest.fail(f"MAVSDK: want {what} within {timeout} s wall, got none")


async def flow(vport, tap):
    drone = System(port=free_port(), sysid=245, compid=190)
    await drone.connect(system_address=f"udpin://127.0.0.1:{vport}")
    try:
        await first(drone.core.connection_state(), lambda s: s.is_connected, what="is_connected")
        h = await first(drone.telemetry.health(), lambda h: h.is_global_position_ok and h.is_home_position_ok,
                        what="health: global position and home ok")
        assert h.is_armable and h.is_gyrometer_calibration_ok and h.is_accelerometer_calibration_ok, f"health: {h}"
        pos = await first(drone.telemetry.position(), what="a position")
        # (at --speedup max the disarmed vehicle has drifted kilometres by now)
        assert abs(pos.latitude_deg - 36.8) < 0.5 and abs(pos.longitude_deg + 121.9) < 0.5, \
            f"want position near 36.8 N 121.9 W (± 0.5°), got {pos}"
        att = await first(drone.telemetry.attitude_euler(), what="an attitude")
        assert all(math.isfinite(v) for v in (att.roll_deg, att.pitch_deg, att.yaw_deg)), f"attitude {att}"
        assert not await first(drone.telemetry.armed(), what="armed state")
        fm = await first(drone.telemetry.flight_mode(), what="a flight mode")
        assert str(fm).endswith("MANUAL"), f"want flight mode MANUAL, got {fm}"

        # Parameters of the vehicle (compid 1) ...
        v = await drone.param.get_param_float("CRUISE_SPEED")
        assert math.isfinite(v) and 0.5 <= v <= 4, f"want CRUISE_SPEED in [0.5, 4] m/s, got {v}"
        await drone.param.set_param_float("CRUISE_SPEED", 1.8)
        got = await drone.param.get_param_float("CRUISE_SPEED")
        assert got == pytest.approx(1.8, abs=1e-6), f"want CRUISE_SPEED 1.8 after set, got {got}"

        # ... the Table 1 mission ...
        items = mission_items()
        await drone.mission.set_return_to_launch_after_mission(False)
        await drone.mission.upload_mission(MissionPlan(items))
        down = await drone.mission.download_mission()
        assert len(down.mission_items) == len(items), f"want {len(items)} items back, got {len(down.mission_items)}"
        for a, b in zip(items, down.mission_items):
            assert abs(a.latitude_deg - b.latitude_deg) <= 1e-7 and abs(a.longitude_deg - b.longitude_deg) <= 1e-7, \
                f"want {a.latitude_deg},{a.longitude_deg} (± 1e-7°), got {b.latitude_deg},{b.longitude_deg}"
        await drone.action.arm()
        await first(drone.telemetry.armed(), lambda a: a, timeout=5, what="armed")
        mark = tap.mark()
        # Subscribe before the command (MAVSDK reports the mode of each heartbeat after subscribing).
        in_mission = asyncio.ensure_future(first(drone.telemetry.flight_mode(), lambda m: str(m).endswith("MISSION"),
                                                 timeout=5, what="flight mode MISSION"))
        await asyncio.sleep(0)
        await drone.mission.start_mission()
        await in_mission
        seen = []
        prog = await first(drone.mission.mission_progress(),
                           lambda p: seen.append((p.current, p.total)) or (p.total == 16 and p.current == 16),
                           timeout=WALL, what="mission_progress 16/16")
        assert await drone.mission.is_mission_finished(), "want is_mission_finished() True"
        currents = [c for c, _ in seen]
        assert currents == sorted(currents), f"want mission_progress non-decreasing, got {seen}"

        # ... and the companion's parameters (1, 191) through the vehicle.
        # select_component() raises ParamError UNKNOWN although the selection takes effect (the bug
        # of docs/mavlink.md §3, measured in 4.1.0; 3.17.4's mavsdk_server has it too).
        with pytest.raises(mavsdk.param.ParamError):
            await drone.param.select_component(191, ProtocolVersion.V1)
        sp = await drone.param.get_param_float("SPD_CRUISE")
        assert sp == pytest.approx(2.0), f"want SPD_CRUISE 2.0 from 191, got {sp}"
        await drone.param.set_param_float("SPD_CRUISE", 2.2)
        sp = await drone.param.get_param_float("SPD_CRUISE")
        assert sp == pytest.approx(2.2, abs=1e-6), f"want SPD_CRUISE 2.2 from 191 after set, got {sp}"
        return prog, mark
    finally:
        drone._stop_mavsdk_server()


def test_mavsdk3_table1_and_params(procs):
    vport, tport, cport = free_port(), free_port(), free_port()
    sitl = procs.sitl([f"udpout:127.0.0.1:{vport}", f"udpout:127.0.0.1:{tport}", f"udpin:127.0.0.1:{cport}"], speedup="max",
               lockstep=True)
    # SPD_NVF_HZ: the companion's estimates are on vehicle time; at the ~400x of lockstep its default 5 Hz is
    # ~16 000 NAMED_VALUE_FLOAT per wall second on each ground link, more than the Python tap reads without
    # the kernel dropping datagrams (it lost MISSION_ITEM_REACHED). The suite does not read them.
    procs.companion(f"udpout:127.0.0.1:{cport}", lockstep=True, params={"SPD_NVF_HZ": 0.1})
    tap = Tap(tport)  # a pymavlink tap on another link: MISSION_ITEM_REACHED / MISSION_CURRENT on the wire
    try:
        _, mark = asyncio.run(asyncio.wait_for(flow(vport, tap), 180))
        # MAVSDK's 16 MissionItems + 1 DO_CHANGE_SPEED = 17 MAVLink items, seq 0..16
        tap.check_mission_done(mark, 16)
        check_companion_flew(sitl.log())
    finally:
        tap.close()
