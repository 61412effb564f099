"""pymavlink 2.4.50 against auv-sitl (and auvspeed run for the component-191 parameters): what a
user's existing script does, unchanged (docs/mavlink.md §2, checklist §16 items 1-8)."""

import time

import pytest
from pymavlink import mavutil, mavwp

from conftest import MISSION, SimClock, command_ack, free_port, gcs, upload_wpl

mavlink = mavutil.mavlink
ALL_ITEMS = list(range(1, 17))  # Table 1: items 1..16 (item 0 is home)
MISSION_SIM_S = 3774.0  # the vehicle's tuning note: Table 1 completes in 3774 s simulated


def to_int_item(m, it):
    """What MAVProxy's `wp load` sends: MISSION_ITEM_INT with lat/lon truncated to 1e-7 degrees."""
    return mavlink.MAVLink_mission_item_int_message(
        m.target_system, m.target_component, it.seq, it.frame, it.command, it.current, it.autocontinue,
        it.param1, it.param2, it.param3, it.param4, int(it.x * 1e7), int(it.y * 1e7), it.z)


def download(m, clock):
    m.waypoint_request_list_send()
    cnt = clock.recv("MISSION_COUNT", wall_timeout=5, cond=lambda x: x.get_srcComponent() == 1)
    items = []
    for seq in range(cnt.count):
        m.mav.mission_request_int_send(m.target_system, m.target_component, seq, 0)
        items.append(clock.recv("MISSION_ITEM_INT", wall_timeout=5, cond=lambda x, s=seq: x.seq == s,
                                what=f"MISSION_ITEM_INT seq {seq}"))
    m.mav.mission_ack_send(m.target_system, m.target_component, 0, 0)
    return cnt.count, items


@pytest.fixture
def vehicle(procs):
    """auv-sitl alone at --speedup max, streaming to a pymavlink GCS."""
    port = free_port()
    procs.sitl([f"udpout:127.0.0.1:{port}"], speedup="max")
    m = gcs(port)
    yield m, SimClock(m)
    m.close()


def test_identity_heartbeat_v2_and_targets(procs):
    # Paced at 20x so the wall-clock heartbeat rate can be measured next to simulated time.
    port = free_port()
    procs.sitl([f"udpout:127.0.0.1:{port}"], speedup=20)
    m = gcs(port)
    assert m.mavlink20(), "want MAVLink 2 from the first byte (pymavlink switched to v2), got v1"
    assert (m.target_system, m.target_component) == (1, 0), f"want pymavlink target 1/0, got {m.target_system}/{m.target_component}"
    hbs = []
    t0 = time.monotonic()
    while len(hbs) < 4 and time.monotonic() - t0 < 8:
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=2)
        if hb is not None and hb.get_srcComponent() == 1:
            hbs.append((time.monotonic(), hb))
    assert len(hbs) == 4, f"want 4 vehicle heartbeats within 8 s wall, got {len(hbs)}"
    for _, hb in hbs:
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
        assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_PX4), \
            f"want type 12 autopilot 12, got {hb.type} {hb.autopilot}"
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, f"want CUSTOM_MODE_ENABLED, got base_mode {hb.base_mode}"
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.custom_mode == 1 << 16, f"want custom_mode 65536 (PX4 MANUAL), got {hb.custom_mode}"
    dt = (hbs[-1][0] - hbs[0][0]) / 3
    assert abs(dt - 1.0) < 0.3, f"want heartbeats at 1 Hz wall (period 1.0 ± 0.3 s), got {dt:.2f} s"
    assert m.flightmode == "MANUAL", f"want pymavlink flightmode MANUAL, got {m.flightmode}"
    assert m.mode_mapping() is mavutil.px4_map, "want pymavlink to pick its PX4 mode map"


def test_v1_frames_accepted(vehicle):
    """A MAVLink 1 client (pymavlink before it has heard v2) is answered."""
    m, clock = vehicle
    from pymavlink.dialects.v10 import common as v1

    # pymavlink's udpin socket sends to the vehicle's address: put a v1-encoded PARAM_REQUEST_READ on it.
    enc = v1.MAVLink(None, srcSystem=254, srcComponent=190)
    frame = enc.param_request_read_encode(1, 0, b"CRUISE_SPEED", -1).pack(enc)
    assert frame[0] == 0xFE, "want a v1 frame"
    m.write(frame)
    pv = clock.recv("PARAM_VALUE", wall_timeout=5, cond=lambda p: p.param_id == "CRUISE_SPEED",
                    what="PARAM_VALUE CRUISE_SPEED answering a MAVLink 1 request")
    assert pv.get_srcComponent() == 1


def test_commands_acked_from_compid_1(vehicle):
    m, clock = vehicle
    # (command, params, expected result, message it must produce or None)
    cases = [
        (mavlink.MAV_CMD_REQUEST_MESSAGE, [148], 0, "AUTOPILOT_VERSION"),
        (mavlink.MAV_CMD_REQUEST_MESSAGE, [242], 0, "HOME_POSITION"),
        (mavlink.MAV_CMD_REQUEST_MESSAGE, [300], 0, "PROTOCOL_VERSION"),
        (mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, [1], 0, "AUTOPILOT_VERSION"),
        (mavlink.MAV_CMD_GET_HOME_POSITION, [], 0, "HOME_POSITION"),
        (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, [245, 1e6], 0, None),
        (mavlink.MAV_CMD_DO_CHANGE_SPEED, [1, 1.8, -1], 0, None),
        (31999, [], mavlink.MAV_RESULT_UNSUPPORTED, None),
    ]
    for cmd, params, want, produces in cases:
        p = (list(params) + [0] * 7)[:7]
        mark = clock.mark()
        m.mav.command_long_send(m.target_system, m.target_component, cmd, 0, *p)
        ack = command_ack(clock, cmd, after=mark)
        assert ack.get_srcComponent() == 1, f"want COMMAND_ACK from compid 1, got {ack.get_srcComponent()}"
        assert ack.result == want, f"command {cmd}: want result {want}, got {ack.result}"
        if produces:
            if produces == "PROTOCOL_VERSION":  # id 300 is not in pymavlink 2.4.50's dialects: UNKNOWN_300
                clock.recv(["PROTOCOL_VERSION", "UNKNOWN_300"], wall_timeout=5, after=mark,
                           what="message id 300 (PROTOCOL_VERSION)")
                continue
            msg = clock.recv(produces, wall_timeout=5, after=mark, what=f"{produces} after command {cmd}")
            if produces == "AUTOPILOT_VERSION":
                need = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                        | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
                assert msg.capabilities & need == need, f"want capabilities ⊇ {need:#x}, got {msg.capabilities:#x}"
                enc = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                assert msg.capabilities & enc, f"want a PARAM_ENCODE_* bit, got {msg.capabilities:#x}"
            if produces == "HOME_POSITION":
                assert abs(msg.latitude - 368000000) <= 1 and abs(msg.longitude + 1219000000) <= 1, \
                    f"want home 36.8 N 121.9 W (± 1e-7°), got {msg.latitude} {msg.longitude}"
    # COMMAND_INT is acknowledged as well.
    m.mav.command_int_send(m.target_system, 1, 0, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 0, 242, 0, 0, 0, 0, 0, 0)
    assert command_ack(clock, mavlink.MAV_CMD_REQUEST_MESSAGE).result == 0
    # SET_MESSAGE_INTERVAL really changes a stream: VFR_HUD off (-1), then back to default (0).
    m.mav.command_long_send(1, 0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 74, -1, 0, 0, 0, 0, 0)
    assert command_ack(clock, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL).result == 0
    seen = [x.get_type() for x in clock.wait_sim(20)]
    assert "VFR_HUD" not in seen[5:], "want no VFR_HUD for 20 s simulated after interval -1, got some"
    m.mav.command_long_send(1, 0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 74, 0, 0, 0, 0, 0, 0)
    assert command_ack(clock, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL).result == 0
    clock.recv("VFR_HUD", sim_timeout=5, what="VFR_HUD after interval 0 (default)")


def test_default_streams_and_health(procs):
    # 20x: the streams keep their simulated-time rates (at --speedup max they are capped per wall second).
    port = free_port()
    procs.sitl([f"udpout:127.0.0.1:{port}"], speedup=20)
    m = gcs(port)
    clock = SimClock(m)
    seen = clock.wait_sim(1.0)
    t0 = clock.s
    seen = clock.wait_sim(20.0)
    span = clock.s - t0
    counts = {}
    for x in seen:
        if x.get_srcComponent() == 1:
            counts[x.get_type()] = counts.get(x.get_type(), 0) + 1
    want = {"ATTITUDE": 10, "LOCAL_POSITION_NED": 10, "GLOBAL_POSITION_INT": 5, "VFR_HUD": 4, "GPS_RAW_INT": 2,
            "SYS_STATUS": 1, "EXTENDED_SYS_STATE": 1, "MISSION_CURRENT": 1, "SERVO_OUTPUT_RAW": 10}
    for name, hz in want.items():
        got = counts.get(name, 0) / span
        assert abs(got - hz) <= 0.2 * hz + 0.1, f"{name}: want {hz} Hz (± 20 %) simulated, got {got:.2f} Hz"
    ss = [x for x in seen if x.get_type() == "SYS_STATUS"][-1]
    bits = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_PREARM_CHECK)
    for field in ("onboard_control_sensors_present", "onboard_control_sensors_enabled", "onboard_control_sensors_health"):
        v = getattr(ss, field)
        assert v & bits == bits, f"SYS_STATUS.{field}: want bits {bits:#x}, got {v:#x}"
    mc = [x for x in seen if x.get_type() == "MISSION_CURRENT"][-1]
    assert hasattr(mc, "total") and hasattr(mc, "mission_state"), "want MISSION_CURRENT extension fields"


@pytest.mark.parametrize("as_int", [True, False], ids=["MISSION_ITEM_INT", "MISSION_ITEM"])
def test_mission_upload_download_compare(vehicle, as_int):
    m, clock = vehicle
    wp = mavwp.MAVWPLoader()
    assert wp.load(str(MISSION)) == 17
    m.waypoint_count_send(wp.count())
    kinds = set()
    while True:
        msg = clock.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], wall_timeout=5,
                         cond=lambda x: x.get_srcComponent() == 1)
        if msg.get_type() == "MISSION_ACK":
            break
        kinds.add(msg.get_type())
        it = wp.wp(msg.seq)
        it.target_system, it.target_component = 1, 0
        m.mav.send(to_int_item(m, it) if as_int else it)
    assert msg.type == mavlink.MAV_MISSION_ACCEPTED, f"want MISSION_ACK ACCEPTED (0), got {msg.type}"
    assert kinds == {"MISSION_REQUEST_INT"}, f"want MISSION_REQUEST_INT only, got {kinds}"
    n, items = download(m, clock)
    assert n == 17, f"want 17 items back, got {n}"
    # MISSION_ITEM carries lat/lon as float32: 36.8° has an ulp of 3.8e-6°.
    tol = 1e-7 if as_int else 4e-6
    for it, back in zip([wp.wp(i) for i in range(17)], items):
        lat, lon = back.x * 1e-7, back.y * 1e-7
        assert abs(lat - it.x) <= tol + 1e-12, f"item {it.seq} lat: want {it.x} (± {tol}°), got {lat}"
        assert abs(lon - it.y) <= tol + 1e-12, f"item {it.seq} lon: want {it.y} (± {tol}°), got {lon}"
        assert abs(back.z - it.z) <= 1e-3, f"item {it.seq} z: want {it.z} (± 1e-3 m), got {back.z}"
        assert (back.command, back.frame) == (it.command, it.frame), \
            f"item {it.seq}: want command/frame {it.command}/{it.frame}, got {back.command}/{back.frame}"


def test_mission_protocol_extras(vehicle):
    m, clock = vehicle
    for mt in (1, 2):  # fence, rally: MAVProxy asks for them
        m.mav.mission_request_list_send(1, 0, mt)
        c = clock.recv("MISSION_COUNT", wall_timeout=5, cond=lambda x, t=mt: x.mission_type == t,
                       what=f"MISSION_COUNT for mission_type {mt}")
        assert c.count == 0, f"mission_type {mt}: want count 0, got {c.count}"
    wp, n, requested, ack = upload_wpl(m, clock)
    assert ack.type == 0 and len(requested) == 17
    m.mav.mission_set_current_send(1, 0, 5)
    mc = clock.recv("MISSION_CURRENT", wall_timeout=5, cond=lambda x: x.seq == 5, what="MISSION_CURRENT seq 5")
    assert mc.total == 17 or mc.total == 16, f"want MISSION_CURRENT.total 17 (or 16 without home), got {mc.total}"
    m.mav.mission_clear_all_send(1, 0, 0)
    a = clock.recv("MISSION_ACK", wall_timeout=5)
    assert a.type == 0, f"want MISSION_ACK ACCEPTED after clear, got {a.type}"
    m.waypoint_request_list_send()
    c = clock.recv("MISSION_COUNT", wall_timeout=5, cond=lambda x: x.mission_type == 0)
    assert c.count == 0, f"want 0 items after MISSION_CLEAR_ALL, got {c.count}"


def test_fly_table1_arm_mode_reached(vehicle):
    """The whole user flow: upload, arducopter_arm, motors_armed_wait, set_mode('MISSION') (pymavlink
    picks px4_map for this vehicle: 'MISSION' = DO_SET_MODE 1|AUTO|GUIDED.., 4, 4), every item reached."""
    m, clock = vehicle
    _, _, _, ack = upload_wpl(m, clock)
    assert ack.type == 0
    m.arducopter_arm()
    assert command_ack(clock, mavlink.MAV_CMD_COMPONENT_ARM_DISARM).result == 0
    m.motors_armed_wait()
    assert m.motors_armed()
    assert "MISSION" in m.mode_mapping()
    mark = clock.mark()
    m.set_mode("MISSION")
    assert command_ack(clock, mavlink.MAV_CMD_DO_SET_MODE, after=mark).result == 0
    hb = clock.recv("HEARTBEAT", wall_timeout=5, after=mark, cond=lambda h: h.get_srcComponent() == 1 and h.custom_mode == 0x04040000,
                    what="heartbeat with custom_mode 0x04040000 (AUTO+MISSION)")
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    # At --speedup max the vehicle drives on in Manual while pymavlink's motors_armed_wait() waits for
    # the next 1 Hz heartbeat (hundreds of simulated seconds): time the mission from item 1 (home).
    t_start = None
    reached = []
    while not reached or reached[-1] != 16:
        last = reached[-1] if reached else 0
        # item 1 (home) may be kilometres behind after the Manual drift: allow 4 missions' time for it
        r = clock.recv("MISSION_ITEM_REACHED", sim_timeout=MISSION_SIM_S * (4 if last == 0 else 1.3), wall_timeout=120, after=mark,
                       cond=lambda x, last=last: x.seq > last)
        reached.append(r.seq)
        if r.seq == 1:
            t_start = clock.s
    t_total = clock.s - t_start
    assert reached == ALL_ITEMS, f"want MISSION_ITEM_REACHED {ALL_ITEMS}, got {reached}"
    assert abs(t_total - MISSION_SIM_S) <= 0.1 * MISSION_SIM_S, \
        f"want Table 1 (items 1 -> 16) in {MISSION_SIM_S} s (± 10 %) simulated, got {t_total:.0f} s"
    mc = clock.recv("MISSION_CURRENT", wall_timeout=5, after=mark, cond=lambda x: x.mission_state == mavlink.MISSION_STATE_COMPLETE,
                    what="MISSION_CURRENT mission_state COMPLETE (5)")
    assert mc.total in (16, 17)


def test_vehicle_params_by_name_and_index(vehicle):
    m, clock = vehicle
    m.param_fetch_all()
    got = {}
    count = None
    while count is None or len(got) < count:
        pv = clock.recv("PARAM_VALUE", wall_timeout=5, cond=lambda p: p.get_srcComponent() == 1,
                        what=f"PARAM_VALUE {len(got)}/{count}")
        count = pv.param_count
        got[pv.param_index] = (pv.param_id, pv.param_value)
    assert sorted(got) == list(range(count)), f"want indices 0..{count - 1}, got {sorted(got)}"
    names = {v[0]: (i, v[1]) for i, v in got.items()}
    assert "CRUISE_SPEED" in names and "SP_TIMEOUT_S" in names, f"want CRUISE_SPEED, SP_TIMEOUT_S, got {sorted(names)}"
    assert m.params["CRUISE_SPEED"] == pytest.approx(names["CRUISE_SPEED"][1])  # pymavlink's own table
    idx, val = names["WP_RADIUS_M"]
    m.mav.param_request_read_send(1, 0, b"", idx)
    pv = clock.recv("PARAM_VALUE", wall_timeout=5, cond=lambda p: p.param_index == idx and p.get_srcComponent() == 1)
    assert pv.param_id == "WP_RADIUS_M" and pv.param_value == pytest.approx(val), f"by index {idx}: got {pv}"
    m.param_set_send("CRUISE_SPEED", 1.7)
    pv = clock.recv("PARAM_VALUE", wall_timeout=5, cond=lambda p: p.param_id == "CRUISE_SPEED")
    assert pv.param_value == pytest.approx(1.7, abs=1e-6), f"want CRUISE_SPEED 1.7 echoed, got {pv.param_value}"
    assert pv.param_type == mavlink.MAV_PARAM_TYPE_REAL32
    m.param_set_send("CRUISE_SPEED", 1e9)  # out of range: answered with the unchanged value
    pv = clock.recv("PARAM_VALUE", wall_timeout=5, cond=lambda p: p.param_id == "CRUISE_SPEED")
    assert pv.param_value == pytest.approx(1.7, abs=1e-6), f"want the refused set answered with 1.7, got {pv.param_value}"
    m.mav.param_request_read_send(1, 0, b"CRUISE_SPEED", -1)
    pv = clock.recv("PARAM_VALUE", wall_timeout=5, cond=lambda p: p.param_id == "CRUISE_SPEED")
    assert pv.param_value == pytest.approx(1.7, abs=1e-6) and pv.param_index == names["CRUISE_SPEED"][0]


def test_companion_params_through_vehicle(procs):
    """A GCS on the vehicle's GCS link reads and sets the companion's (1, 191) parameters: the vehicle
    routes them to the companion's link and the answers back."""
    gport, cport = free_port(), free_port()
    procs.sitl([f"udpout:127.0.0.1:{gport}", f"udpin:127.0.0.1:{cport}"], speedup=20)
    procs.companion(f"udpout:127.0.0.1:{cport}")
    m = gcs(gport)
    clock = SimClock(m)
    clock.recv("HEARTBEAT", wall_timeout=10, cond=lambda h: h.get_srcComponent() == 191,
               what="the companion's heartbeat (1/191) through the vehicle")
    assert m.target_system == 1 and m.target_component == 0, "the companion must not capture pymavlink's target"
    # By name, addressed to 191.
    m.mav.param_request_read_send(1, 191, b"SPD_CRUISE", -1)
    pv = clock.recv("PARAM_VALUE", wall_timeout=5, cond=lambda p: p.get_srcComponent() == 191 and p.param_id == "SPD_CRUISE")
    assert pv.param_value == pytest.approx(2.0), f"want SPD_CRUISE 2.0 (table default), got {pv.param_value}"
    idx, count = pv.param_index, pv.param_count
    # By index.
    m.mav.param_request_read_send(1, 191, b"", idx)
    pv2 = clock.recv("PARAM_VALUE", wall_timeout=5, cond=lambda p: p.get_srcComponent() == 191 and p.param_index == idx)
    assert pv2.param_id == "SPD_CRUISE"
    # Set.
    m.mav.param_set_send(1, 191, b"SPD_CRUISE", 2.2, mavlink.MAV_PARAM_TYPE_REAL32)
    pv3 = clock.recv("PARAM_VALUE", wall_timeout=5, cond=lambda p: p.get_srcComponent() == 191 and p.param_id == "SPD_CRUISE")
    assert pv3.param_value == pytest.approx(2.2, abs=1e-6), f"want SPD_CRUISE 2.2 echoed by 191, got {pv3.param_value}"
    # PARAM_REQUEST_LIST to (1, 0): both components answer; pymavlink keeps them apart.
    m.mav.param_request_list_send(1, 0)
    seen = {1: set(), 191: set()}
    counts = {}
    t0 = time.monotonic()
    while (len(seen[1]) < counts.get(1, 1) or len(seen[191]) < counts.get(191, 1)) and time.monotonic() - t0 < 15:
        pv = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
        if pv is None:
            continue
        c = pv.get_srcComponent()
        seen.setdefault(c, set()).add(pv.param_index)
        counts[c] = pv.param_count
    assert len(seen[191]) == counts.get(191) == count, f"want all {count} params of 191, got {len(seen[191])}"
    assert len(seen[1]) == counts.get(1), f"want all {counts.get(1)} params of 1, got {len(seen[1])}"
    assert m.param_state[(1, 191)].params["SPD_CRUISE"] == pytest.approx(2.2, abs=1e-6)
    assert "CRUISE_SPEED" in m.param_state[(1, 1)].params and "CRUISE_SPEED" not in m.param_state[(1, 191)].params


def test_set_mode_with_companion_heartbeats(procs):
    """Trap: pymavlink's set_mode() decides PX4 vs ArduPilot from the *last* HEARTBEAT of the vehicle's
    sysid, whichever component sent it. Right after the companion's (autopilot INVALID) heartbeat,
    set_mode('MISSION') takes the ArduPilot path with px4_map's tuple and raises. The robust pattern
    (what tests/ground/pymavlink_mission.py does): wait for a compid-1 heartbeat, then set_mode."""
    gport, cport = free_port(), free_port()
    procs.sitl([f"udpout:127.0.0.1:{gport}", f"udpin:127.0.0.1:{cport}"], speedup=20)
    procs.companion(f"udpout:127.0.0.1:{cport}")
    m = gcs(gport)
    clock = SimClock(m)
    clock.recv("HEARTBEAT", wall_timeout=10, cond=lambda h: h.get_srcComponent() == 191)
    with pytest.raises(Exception):
        m.set_mode("LOITER")  # the last heartbeat is the companion's: ArduPilot path, px4_map tuple
    clock.recv("HEARTBEAT", wall_timeout=5, cond=lambda h: h.get_srcComponent() == 1)
    mark = clock.mark()
    m.set_mode("LOITER")  # px4_map LOITER = AUTO + LOITER = this vehicle's Hold
    ack = command_ack(clock, mavlink.MAV_CMD_DO_SET_MODE, after=mark)
    assert ack.result == 0, f"want DO_SET_MODE accepted, got {ack.result}"
    clock.recv("HEARTBEAT", wall_timeout=5, after=mark, cond=lambda h: h.get_srcComponent() == 1 and h.custom_mode == 0x03040000,
               what="heartbeat custom_mode 0x03040000 (Hold)")
    # The mode number form works whatever heartbeat came last ('mode 1' etc. in MAVProxy terms).
    mark = clock.mark()
    m.mav.command_long_send(1, 0, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 1, 0, 0, 0, 0, 0)
    assert command_ack(clock, mavlink.MAV_CMD_DO_SET_MODE, after=mark).result == 0
    clock.recv("HEARTBEAT", wall_timeout=5, after=mark, cond=lambda h: h.get_srcComponent() == 1 and h.custom_mode == 1 << 16,
               what="heartbeat custom_mode 65536 (Manual)")


def test_set_mode_message_id_11(vehicle):
    """Older scripts send SET_MODE (id 11) instead of DO_SET_MODE."""
    m, clock = vehicle
    m.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0x03040000)
    clock.recv("HEARTBEAT", wall_timeout=5, cond=lambda h: h.get_srcComponent() == 1 and h.custom_mode == 0x03040000,
               what="heartbeat custom_mode 0x03040000 (Hold) after SET_MODE")
    m.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 1 << 16)
    clock.recv("HEARTBEAT", wall_timeout=5, cond=lambda h: h.get_srcComponent() == 1 and h.custom_mode == 1 << 16,
               what="heartbeat custom_mode 65536 (Manual) after SET_MODE")


def test_frames_nan_params_and_mission_start(vehicle):
    """Items in frames 0, 3, 5 and 6 with NaN params (MAVSDK's yaw) and a DO_CHANGE_SPEED item with x = y = 0,
    z = NaN (MAVSDK's form) are accepted as sent; MAV_CMD_MISSION_START (300) starts the mission."""
    m, clock = vehicle
    nan = float("nan")
    lat, lon = 368000000, -1219000000
    items = [  # seq, frame, command, p1..p4, x, y, z
        (0, 0, 16, 0, 0, 0, 0, lat, lon, 0.0),
        (1, 3, 16, 0, 15, 0, nan, lat + 9011, lon, -10.0),
        (2, 2, 178, 1, 2.0, -1, 0, 0, 0, nan),
        (3, 6, 16, 0, 15, 0, nan, lat + 18022, lon, -20.0),
        (4, 5, 16, 0, 15, 0, nan, lat + 27033, lon, -30.0),
    ]
    m.mav.mission_count_send(1, 0, len(items), 0)
    while True:
        msg = clock.recv(["MISSION_REQUEST_INT", "MISSION_ACK"], wall_timeout=5, cond=lambda x: x.get_srcComponent() == 1)
        if msg.get_type() == "MISSION_ACK":
            break
        s, fr, cmd, p1, p2, p3, p4, x, y, z = items[msg.seq]
        m.mav.mission_item_int_send(1, 0, s, fr, cmd, int(s == 0), 1, p1, p2, p3, p4, x, y, z)
    assert msg.type == 0, f"want MISSION_ACK ACCEPTED for frames 0/3/5/6 + NaN params, got {msg.type}"
    n, back = download(m, clock)
    assert n == len(items)
    for it, b in zip(items, back):
        assert (b.frame, b.command, b.x, b.y) == (it[1], it[2], it[7], it[8]), f"item {it[0]}: want {it}, got {b}"
    m.arducopter_arm()
    mark = clock.mark()
    m.mav.command_long_send(1, 0, mavutil.mavlink.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = command_ack(clock, mavutil.mavlink.MAV_CMD_MISSION_START, after=mark)
    assert ack.result == 0, f"want MISSION_START accepted, got {ack.result}"
    clock.recv("HEARTBEAT", wall_timeout=5, after=mark, cond=lambda h: h.get_srcComponent() == 1 and h.custom_mode == 0x04040000,
               what="heartbeat custom_mode 0x04040000 (Mission) after MISSION_START")
