"""MAVProxy 1.8.75 (installed with --no-deps: pymavlink + pyserial are all its console, link, param,
wp, mode, arm, ftp and cmdlong modules import) as the ground station of auv-sitl + auvspeed run.

MAVProxy prints to its console only; it has no simulated clock, so these waits are wall-clock ones with
the reason stated. The vehicle runs in real time: the companion asks for 50 Hz ATTITUDE/LOCAL_POSITION_NED/SERVO_OUTPUT_RAW
on every link, and at 10x that is 1500 messages per wall second, more than MAVProxy handles (it then
answers mission requests seconds late)."""

import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from conftest import MISSION, free_port

MAVPROXY = shutil.which("mavproxy.py") or str(Path(os.sys.executable).parent / "mavproxy.py")
pytestmark = pytest.mark.skipif(not Path(MAVPROXY).exists(), reason="MAVProxy not installed in this venv")


class Console:
    """mavproxy.py with its stdin on a pipe (the way a user types at the MAV> prompt) and its output
    in a log file that expect() reads as it grows."""

    def __init__(self, p, w, path, log):
        self.p, self.w, self.path, self.log, self.pos, self.buf = p, w, path, log, 0, ""

    def send(self, line):
        os.write(self.w, (line + "\n").encode())

    def close(self):
        self.p.kill()  # MAVProxy ignores `exit` (unless requireexit is set) and SIGTERM; nothing to save here
        try:
            self.p.wait(3)
        except subprocess.TimeoutExpired:
            self.p.kill()
            self.p.wait(5)
        try:
            os.close(self.w)
        except OSError:
            pass
        self.log.close()

    def read_new(self):
        text = self.path.read_text(errors="replace")
        new = text[self.pos:]
        self.pos = len(text)
        return new

    def expect(self, pattern, timeout, what=None):
        """Wait until `pattern` (regex) appears in output not yet matched by an earlier expect()."""
        rx = re.compile(pattern)
        t_end = time.monotonic() + timeout
        while True:
            self.buf += self.read_new()
            mo = rx.search(self.buf)
            if mo:
                seen = self.buf[:mo.end()]
                self.buf = self.buf[mo.end():]
                return mo, seen
            if time.monotonic() > t_end:
                pytest.fail(f"MAVProxy: want {what or pattern!r} within {timeout} s wall, got:\n{self.buf[-3000:]}")
            time.sleep(0.05)


@pytest.fixture
def mavproxy(procs, tmp_path):
    gport, cport = free_port(), free_port()
    procs.sitl([f"udpout:127.0.0.1:{gport}", f"udpin:127.0.0.1:{cport}"], speedup=1)  # MAVProxy (Python) falls behind the 50 Hz streams the companion asks for at higher speed-ups
    procs.companion(f"udpout:127.0.0.1:{cport}")
    # stdin must be a pipe MAVProxy reads its commands from
    r, w = os.pipe()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    log = open(tmp_path / "mavproxy.log", "w")
    p = subprocess.Popen([MAVPROXY, f"--master=udpin:127.0.0.1:{gport}", "--source-system=255"],
                         stdin=r, stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path, env=env, start_new_session=True)
    os.close(r)
    con = Console(p, w, tmp_path / "mavproxy.log", log)
    yield con
    con.close()


def test_mavproxy_session(mavproxy, tmp_path):
    con = mavproxy
    con.expect(r"Detected vehicle 1:1", 15, "the vehicle detected")
    out = con.expect(r"Mode MANUAL|MANUAL>", 10, "mode MANUAL decoded from the PX4 heartbeat")[1]
    assert "Traceback" not in out, f"want no Python traceback from MAVProxy's default modules, got:\n{out}"

    con.send(f"wp load {MISSION}")
    con.expect(r"Loaded 17 waypoints", 10)
    con.expect(r"Sent all 17 waypoints|Sent waypoint 16|WP_ACK", 10, "the 17 items sent and acknowledged")
    con.send("wp list")
    con.expect(r"Requested 17 waypoints|Saved 17 waypoints", 10, "17 items downloaded")

    # Parameters of the vehicle: MAVFTP is tried first and NAKed at once, so no ~11 s stall.
    t0 = time.monotonic()
    con.send("param fetch")
    con.expect(r"Received (\d+) parameters", 6, "the vehicle's parameter list within 6 s (MAVFTP NAK, no 11 s stall)")
    dt = time.monotonic() - t0
    assert dt < 6, f"want param fetch done in < 6 s wall (FTP NAKed), got {dt:.1f} s"
    con.send("param show CRUISE_SPEED")
    mo, _ = con.expect(r"CRUISE_SPEED\s+([-0-9.]+)", 5)
    assert float(mo.group(1)) == pytest.approx(1.5, abs=0.6), f"want CRUISE_SPEED near its default, got {mo.group(1)}"

    con.send("arm throttle")
    con.expect(r"ARMED", 5, "ARMED")
    # `mode MISSION` is broken in MAVProxy 1.8.75 for every PX4 heartbeat (see the xfail below);
    # the mode number works: `mode 4` sends DO_SET_MODE with base mode AUTO_ENABLED (4) -> Mission.
    con.send("mode 4")
    con.expect(r"Mode MISSION|MISSION>", 8, "mode MISSION after `mode 4`")
    con.expect(r"waypoint 2", 10, "MAVProxy reporting MISSION_CURRENT 2 (item 1, home, reached)")

    # Parameters of the companion (1, 191), through the vehicle.
    con.send("set target_component 191")
    t0 = time.monotonic()
    con.send("param fetch")
    con.expect(r"Received (\d+) parameters", 6, "the companion's parameter list")
    con.send("param show SPD_CRUISE")
    mo, _ = con.expect(r"SPD_CRUISE\s+([-0-9.]+)", 5)
    assert float(mo.group(1)) == pytest.approx(2.0), f"want SPD_CRUISE 2.0 on 191, got {mo.group(1)}"
    con.send("param set SPD_CRUISE 2.2")
    time.sleep(1.0)  # MAVProxy's set queue; the echo updates its table
    con.send("param show SPD_CRUISE")
    mo, _ = con.expect(r"SPD_CRUISE\s+([-0-9.]+)", 5)
    assert float(mo.group(1)) == pytest.approx(2.2, abs=1e-4), f"want SPD_CRUISE 2.2 after set, got {mo.group(1)}"
    con.send("set target_component 1")


@pytest.mark.xfail(strict=True, reason="MAVProxy 1.8.75 bug: for an autopilot-PX4 heartbeat `mode MISSION` passes "
                   "pymavlink's px4_map tuple to set_mode() and fails with 'ERROR in command [MISSION]: required "
                   "argument is not a float'; nothing is sent. Use `mode 4` (or `long DO_SET_MODE 1 4 4`).")
def test_mavproxy_mode_by_name(mavproxy):
    con = mavproxy
    con.expect(r"Detected vehicle 1:1", 15)
    con.send(f"wp load {MISSION}")
    con.expect(r"Loaded 17 waypoints", 10)
    time.sleep(1.0)
    con.send("mode MISSION")
    _, out = con.expect(r"Mode MISSION|MISSION>|ERROR in command", 5)
    assert "ERROR" not in out, out
