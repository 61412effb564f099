#!/usr/bin/env python3
"""Fly the Table 1 mission with MAVSDK-Python 3.x (gRPC API, bundled mavsdk_server) and print progress.

    auv-sitl --speedup 20 &                       # API link: udpout:127.0.0.1:14540
    python3 tests/ground/mavsdk_mission.py udpin://0.0.0.0:14540

Needs `pip install "mavsdk==3.17.4"` (a plain `pip install mavsdk` now gives the 4.x native binding,
whose API differs: see tests/interop/test_mavsdk4.py). Tested by tests/interop/test_ground.py.
"""
import argparse
import asyncio
import sys
from pathlib import Path

from mavsdk import System
from mavsdk.mission import MissionItem, MissionPlan

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("url", nargs="?", default="udpin://0.0.0.0:14540", help="MAVSDK connection URL")
ap.add_argument("--mission", default=str(Path(__file__).resolve().parents[2] / "params/missions/adcp_sss.waypoints"))
ap.add_argument("--grpc-port", type=int, default=50051, help="port of the mavsdk_server this script starts")
args = ap.parse_args()


def table1(path):
    """Items 1..16 of the QGC WPL file (item 0 is the home position) as MissionItems."""
    items = []
    for line in Path(path).read_text().splitlines()[1:]:
        f = line.split("\t")
        if len(f) < 12 or int(f[0]) == 0:
            continue
        nan = float("nan")
        items.append(MissionItem(float(f[8]), float(f[9]), float(f[10]),  # lat, lon, altitude (depth < 0)
                                 nan, True, nan, nan, MissionItem.CameraAction.NONE,  # speed, fly-through, gimbal
                                 nan, nan, 15.0, nan, nan, MissionItem.VehicleAction.NONE))  # 15 m acceptance
    return items


async def main():
    drone = System(port=args.grpc_port)
    await drone.connect(system_address=args.url)
    async for state in drone.core.connection_state():
        if state.is_connected:
            print("connected")
            break
    async for health in drone.telemetry.health():  # the usual MAVSDK example wait
        if health.is_global_position_ok and health.is_home_position_ok:
            print("position and home ok")
            break

    items = table1(args.mission)
    await drone.mission.set_return_to_launch_after_mission(False)
    await drone.mission.upload_mission(MissionPlan(items))
    print(f"uploaded {len(items)} mission items")
    await drone.action.arm()
    print("armed")
    await drone.mission.start_mission()
    print("mission started")
    async for p in drone.mission.mission_progress():
        print(f"progress {p.current}/{p.total}")
        if p.total and p.current == p.total:
            break
    print("mission complete" if await drone.mission.is_mission_finished() else "mission NOT finished")
    drone._stop_mavsdk_server()  # the server this script started


try:
    asyncio.run(asyncio.wait_for(main(), 600))
except asyncio.TimeoutError:
    sys.exit("timed out")
