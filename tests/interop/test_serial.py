"""Serial: `auvspeed run --connect serial:PTY:BAUD` against `auv-sitl --link serial:PTY:BAUD`, a full
Table 1 mission in lockstep (one control period per companion setpoint, so the companion really closes
the loop over the serial link). The serial line is two pseudo-terminals joined by a relay thread in the
test (what `socat pty,raw pty,raw` does, without the extra package). Simulated times are read from the
vehicle's log ("mission item N reached at t = X s"): a pymavlink GCS on a UDP link would see ~15 000
messages per wall second in lockstep (50 Hz ATTITUDE/LOCAL_POSITION_NED/SERVO_OUTPUT_RAW on every link
at ~100x) and lose datagrams."""

import errno
import os
import re
import select
import subprocess
import threading
import tty

import pytest

from conftest import MISSION

MISSION_SIM_S = 3774.0  # Table 1 under the vehicle's own speed control


class PtyPair:
    """Two ptys whose masters are cross-connected: bytes written to slave A come out of slave B and back."""

    def __init__(self):
        self.ma, sa = os.openpty()
        self.mb, sb = os.openpty()
        for fd in (sa, sb):
            tty.setraw(fd)
        self.path_a, self.path_b = os.ttyname(sa), os.ttyname(sb)
        self._slaves = (sa, sb)  # kept open so the ptys survive until both programs have opened them
        for fd in (self.ma, self.mb):
            os.set_blocking(fd, False)
        self.bytes = {"a->b": 0, "b->a": 0}
        self.dropped = 0
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self):
        peer = {self.ma: (self.mb, "a->b"), self.mb: (self.ma, "b->a")}
        while not self._stop.is_set():
            r, _, _ = select.select([self.ma, self.mb], [], [], 0.1)
            for fd in r:
                try:
                    data = os.read(fd, 65536)
                except OSError as e:
                    if e.errno in (errno.EAGAIN, errno.EIO):
                        continue
                    raise
                dst, key = peer[fd]
                try:
                    n = os.write(dst, data)
                except OSError as e:
                    if e.errno not in (errno.EAGAIN, errno.EIO):
                        raise
                    n = 0
                self.bytes[key] += n
                self.dropped += len(data) - n  # a full buffer on the far side: lost, as on a real line

    def close(self):
        self._stop.set()
        self._th.join(2)
        for fd in (self.ma, self.mb, *self._slaves):
            try:
                os.close(fd)
            except OSError:
                pass


def test_serial_companion_full_mission_lockstep(procs):
    pair = PtyPair()
    try:
        v = procs.sitl([f"serial:{pair.path_a}:115200"], lockstep=True,
                       extra=["--mission", MISSION, "--start-mission", "--exit-on-complete", "--duration-s", "4500"])
        c = procs.companion(f"serial:{pair.path_b}:115200", lockstep=True)
        try:
            v.proc.wait(240)
        except subprocess.TimeoutExpired:
            pytest.fail(f"want Table 1 done within 240 s wall in lockstep over serial, got:\n{v.tail()}")
        log = re.sub(r"\x1b\[[0-9;]*m", "", v.log())
        assert v.proc.returncode == 0, f"want auv-sitl to exit 0, got {v.proc.returncode}:\n{v.tail()}"
        # Simulated times from the vehicle's own log: "mission item N reached at t = X s".
        reached = [(int(n), float(t)) for n, t in re.findall(r"mission item (\d+) reached at t = ([0-9.]+) s", log)]
        seqs = [n for n, _ in reached]
        assert seqs == list(range(1, 17)), f"want items 1..16 reached in order, got {seqs}"
        # 3774 s is the vehicle's own cruise control; the companion commands u_com within
        # [SPD_U_MIN, SPD_U_MAX] = [1.8, 2.5] m/s, so the same ~7.5 km take between ~3000 s and ~4200 s.
        t_end = reached[-1][1]
        assert 2700 <= t_end <= 4700, f"want Table 1 done in 2700..4700 s simulated with the companion, got {t_end:.0f} s"
        assert "mission complete" in log
        # The companion had the speed authority (its setpoints arrived over serial) and lockstep rarely waited.
        assert "companion speed setpoints live" in log, "want the vehicle to report the companion's setpoints live"
        timeouts = [int(x) for x in re.findall(r"\((\d+) such ticks so far\)", log)]
        ticks = int(MISSION_SIM_S * 50)
        assert not timeouts or timeouts[-1] < 0.01 * ticks, \
            f"want < 1 % of {ticks} lockstep periods to time out waiting for the companion, got ≥ {timeouts[-1]}"
        assert pair.bytes["a->b"] > 1e6 and pair.bytes["b->a"] > 1e5, f"serial traffic: {pair.bytes}"
        assert c.alive(), f"the companion should still be running:\n{c.tail()}"
    finally:
        procs.stop_all()
        pair.close()
