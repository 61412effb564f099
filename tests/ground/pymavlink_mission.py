#!/usr/bin/env python3
"""Fly the Table 1 mission (params/missions/adcp_sss.waypoints) with pymavlink and print progress.

    auv-sitl --speedup 20 &                        # ground-station link: udpout:127.0.0.1:14550
    python3 tests/ground/pymavlink_mission.py udpin:0.0.0.0:14550

Works unchanged against any MAVLink vehicle that takes a QGC WPL mission; nothing here is special to
auv-sitl (tested by tests/interop/test_ground.py). Needs `pip install pymavlink==2.4.50`.
"""
import argparse
import sys
import time
from pathlib import Path

from pymavlink import mavutil, mavwp

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("url", nargs="?", default="udpin:0.0.0.0:14550", help="pymavlink connection string")
ap.add_argument("--mission", default=str(Path(__file__).resolve().parents[2] / "params/missions/adcp_sss.waypoints"))
ap.add_argument("--timeout", type=float, default=600, help="give up after this many wall seconds")
args = ap.parse_args()

# 1. Connect. The vehicle streams MAVLink 2 on its own, so udpin: only has to listen.
m = mavutil.mavlink_connection(args.url, source_system=255)
hb = m.wait_heartbeat(timeout=30)
if hb is None:
    sys.exit(f"no heartbeat on {args.url}")
print(f"connected to system {m.target_system}: {mavutil.mavlink.enums['MAV_TYPE'][hb.type].name}, mode {m.flightmode}")


def wait(types, timeout=5.0, **cond):
    """Next message of one of `types` whose fields equal `cond`, or exit."""
    end = time.time() + timeout
    while time.time() < end:
        msg = m.recv_match(type=types, blocking=True, timeout=0.5)
        if msg is not None and all(getattr(msg, k) == v for k, v in cond.items()):
            return msg
    sys.exit(f"timed out waiting for {types} {cond}")


# 2. Upload the mission: MISSION_COUNT, then answer each request. Vehicles send MISSION_REQUEST_INT
#    (current) or MISSION_REQUEST (old): handle both, and answer with MISSION_ITEM_INT (lat/lon * 1e7).
wp = mavwp.MAVWPLoader(target_system=m.target_system, target_component=m.target_component)
n = wp.load(args.mission)
print(f"uploading {n} items from {args.mission}")
m.waypoint_count_send(wp.count())
while True:
    msg = wait(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"])
    if msg.get_type() == "MISSION_ACK":
        if msg.type != mavutil.mavlink.MAV_MISSION_ACCEPTED:
            sys.exit(f"mission rejected: {msg}")
        break
    it = wp.wp(msg.seq)
    m.mav.mission_item_int_send(m.target_system, m.target_component, it.seq, it.frame, it.command, it.current,
                                it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                                int(it.x * 1e7), int(it.y * 1e7), it.z)
print("mission accepted")

# 3. Arm, and wait until the vehicle's heartbeat says armed.
m.arducopter_arm()
m.motors_armed_wait()
print("armed")

# 4. Start the mission. set_mode() picks PX4 or ArduPilot mode numbers from the *last* heartbeat of the
#    vehicle's system id; a companion computer (component 191) sends heartbeats too, so take one from
#    the autopilot (component 1) right before the call.
while wait("HEARTBEAT").get_srcComponent() != 1:
    pass
m.set_mode("MISSION" if "MISSION" in (m.mode_mapping() or {}) else "AUTO")
wait("COMMAND_ACK", command=mavutil.mavlink.MAV_CMD_DO_SET_MODE)

# 5. Progress: MISSION_ITEM_REACHED for each item, with the vehicle's clock (simulated time on a SITL).
last = wp.count() - 1
t_end = time.time() + args.timeout
t_boot = 0.0
while time.time() < t_end:
    msg = m.recv_match(type=["MISSION_ITEM_REACHED", "ATTITUDE", "STATUSTEXT"], blocking=True, timeout=1)
    if msg is None:
        continue
    if msg.get_type() == "ATTITUDE" and msg.get_srcComponent() == 1:
        t_boot = msg.time_boot_ms / 1000
    elif msg.get_type() == "STATUSTEXT":
        print(f"  [{msg.get_srcSystem()}/{msg.get_srcComponent()}] {msg.text}")
    elif msg.get_type() == "MISSION_ITEM_REACHED":
        print(f"t = {t_boot:8.1f} s  reached item {msg.seq}/{last}")
        if msg.seq == last:
            print("mission complete")
            sys.exit(0)
sys.exit("timed out before the last item")
