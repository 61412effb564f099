"""MAVLink 2 signing with a shared key (docs/mavlink.md §12).

- The companion (`auvspeed run --signing-key FILE`) accepts only frames signed with its key and signs
  what it sends: checked here with pymavlink's `setup_signing` through the vehicle's router (which
  forwards frames byte for byte, signature included).
- The vehicle side (`auv-sitl run --signing-key FILE`): signed setpoints accepted; unsigned or wrongly
  signed ones rejected, counted and reported, and the speed authority falling back to the autopilot's own
  cruise control after SP_TIMEOUT_S.
"""

import time

import pytest
from pymavlink import mavutil

from conftest import SimClock, free_port, gcs

KEY = bytes(range(1, 33))
WRONG = bytes(range(101, 133))


def key_file(tmp_path, key, name="key.hex"):
    p = tmp_path / name
    p.write_text(key.hex() + "\n")
    return p


def ask_191(m, clock, wall=2.0):
    """PARAM_REQUEST_READ SPD_CRUISE to (1, 191) through the vehicle, sent 3 times; the answer or None."""
    for _ in range(3):
        mark = clock.mark()
        m.mav.param_request_read_send(1, 191, b"SPD_CRUISE", -1)
        t_end = time.monotonic() + wall / 3
        while time.monotonic() < t_end:
            clock._read(0.05)
            for x in clock.since(mark):
                if x.get_type() == "PARAM_VALUE" and x.get_srcComponent() == 191:
                    return x
    return None


def test_companion_accepts_only_signed_frames(procs, tmp_path):
    gport, cport = free_port(), free_port()
    procs.sitl([f"udpout:127.0.0.1:{gport}", f"udpin:127.0.0.1:{cport}"], speedup=5)
    comp = procs.companion(f"udpout:127.0.0.1:{cport}", extra=["--signing-key", key_file(tmp_path, KEY)])
    m = gcs(gport)
    clock = SimClock(m)

    # Unsigned GCS: the companion's heartbeats (signed) still come through the router, but its answers
    # to unsigned requests do not exist.
    hb = clock.recv("HEARTBEAT", wall_timeout=10, cond=lambda h: h.get_srcComponent() == 191,
                    what="the companion's (signed) heartbeat")
    assert hb.get_srcSystem() == 1
    assert ask_191(m, clock) is None, "want no answer from 191 to an unsigned PARAM_REQUEST_READ, got one"

    # Wrong key: refused as well.
    m.setup_signing(WRONG, sign_outgoing=True, allow_unsigned_callback=lambda mav, msg_id: True, link_id=1)
    assert ask_191(m, clock) is None, "want no answer from 191 to a wrongly signed PARAM_REQUEST_READ, got one"
    assert m.mav.signing.badsig_count > 0, "want pymavlink to see the companion's frames as badly signed under the wrong key"

    # The shared key: answered, and the answer verifies.
    m.setup_signing(KEY, sign_outgoing=True, allow_unsigned_callback=lambda mav, msg_id: True, link_id=1)
    good_before = m.mav.signing.goodsig_count
    pv = ask_191(m, clock, wall=3.0)
    assert pv is not None, "want PARAM_VALUE SPD_CRUISE from 191 to a request signed with the shared key, got none"
    assert pv.param_value == pytest.approx(2.0)
    assert m.mav.signing.goodsig_count > good_before, "want the companion's answer correctly signed"
    assert comp.alive()
    # Against this unsigned vehicle the keyed companion refuses all telemetry, so it never commands
    # (and says nothing about it: rust-mavlink drops bad-signature frames silently).
    comp.stop()
    # the summary `auvspeed run` prints when it stops (src/companion/core/summary.rs)
    stats = comp.log().rsplit("auvspeed run: stopped", 1)[-1]
    assert "setpoints sent 0 " in stats, f"want no setpoints from a keyed companion on an unsigned vehicle, got {stats}"


def test_vehicle_accepts_signed_setpoints_rejects_others_and_falls_back(procs, tmp_path):
    # The contract this test pins down (for the vehicle's owner): with --signing-key the vehicle signs
    # what it sends and verifies what it receives (per link, replay window as rust-mavlink's).
    gport, cport = free_port(), free_port()
    key = key_file(tmp_path, KEY)
    # Lockstep, so that the companion has the speed authority whatever the machine's load (free-running,
    # a starved companion's stream flaps and is reported as flapping, not live). 50 ms per tick without
    # a setpoint: the wrong-key phase goes stale after 1 s simulated = 50 ticks, 2.5 s of wall time.
    v = procs.sitl([f"udpout:127.0.0.1:{gport}", f"udpin:127.0.0.1:{cport}"], lockstep=True,
                   extra=["--signing-key", key, "--lockstep-wait-ms", "50"])
    time.sleep(0.5)
    if not v.alive():
        pytest.fail(f"auv-sitl --signing-key: exited {v.proc.returncode}: {v.tail(5)}")
    # SPD_NVF_HZ low: in lockstep the companion's vehicle-time estimates would be thousands of NAMED_VALUE_FLOAT
    # per wall second on the GCS link, more than pymavlink (verifying every signature in Python) reads
    # before the kernel drops datagrams, this test's STATUSTEXT among them (seen once in five runs).
    # The ground station listens before the companion starts: in lockstep at --speedup max the
    # vehicle says "setpoints live" once, ~2 s simulated (milliseconds of wall time) after the
    # companion's first setpoint, and a socket bound after that misses it (seen on a loaded machine).
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gport}", source_system=255)
    m.setup_signing(KEY, sign_outgoing=True, link_id=1)
    comp = procs.companion(f"udpout:127.0.0.1:{cport}", lockstep=True, extra=["--signing-key", key], params={"SPD_NVF_HZ": 0.1})
    assert m.wait_heartbeat(timeout=10) is not None, "want a signed vehicle heartbeat"
    clock = SimClock(m)
    # 1. signed companion setpoints accepted: the vehicle reports them live
    clock.recv("STATUSTEXT", sim_timeout=20, cond=lambda s: "setpoints live" in s.text,
               what="STATUSTEXT 'companion speed setpoints live'")
    # 2. an unsigned SET_ATTITUDE_TARGET (spoofing 1/191) is rejected and counted
    spoof = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    spoof.signing.sign_outgoing = False
    # (the installed pymavlink dialect has no thrust_body extension: full thrust through `thrust`)
    frame = spoof.set_attitude_target_encode(0, 1, 1, 128 | 7, [1, 0, 0, 0], 0, 0, 0, 1.0).pack(spoof)
    m.write(frame)
    clock.recv("STATUSTEXT", sim_timeout=5, cond=lambda s: "Rejected" in s.text and "sign" in s.text.lower(),
               what="STATUSTEXT 'Rejected: ... unsigned/bad signature'")
    # 3. the companion with a wrong key: its setpoints are rejected, the vehicle falls back after SP_TIMEOUT_S
    comp.stop()
    procs.companion(f"udpout:127.0.0.1:{cport}", lockstep=True, extra=["--signing-key", key_file(tmp_path, WRONG, "wrong.hex")],
                    name="auvspeed-wrong-key", params={"SPD_NVF_HZ": 0.1})
    # (the vehicle splits STATUSTEXT longer than 50 chars into chunks; the first reads
    # "companion speed setpoints stale (1.0 s): own speed")
    clock.recv("STATUSTEXT", sim_timeout=10, cond=lambda s: "stale" in s.text and "own speed" in s.text,
               what="STATUSTEXT 'companion speed setpoints stale ... own speed control'")
