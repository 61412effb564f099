"""Fixtures of the interoperability suite: `auv-sitl` and `auvspeed run` as child processes on free
loopback ports, and helpers that wait in *simulated* time (the vehicle's `time_boot_ms`).

The binaries are built once by tests/run.sh (`cargo build --release -p auv-sitl -p auvspeed`); the
fixtures only start `target/release/...` (override with AUV_SITL_BIN / AUVSPEED_BIN).
"""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SITL_BIN = Path(os.environ.get("AUV_SITL_BIN", ROOT / "target/release/auv-sitl"))
COMP_BIN = Path(os.environ.get("AUVSPEED_BIN", ROOT / "target/release/auvspeed"))
MISSION = ROOT / "params/missions/adcp_sss.waypoints"
GROUND = ROOT / "tests/ground"

# The companion's default observer (`ts`) needs params/observer_gains.toml to match the current model;
# the suite tests the MAVLink side, so it uses the observer that needs no gains file.
COMPANION_OBSERVER = os.environ.get("AUVSPEED_OBSERVER", "ts-pole-shift")

_used_ports = set()


def free_port(kind=socket.SOCK_DGRAM):
    """A loopback port that is free for UDP (and TCP) right now, never handed out twice per session."""
    for _ in range(100):
        s = socket.socket(socket.AF_INET, kind)
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        t = socket.socket(socket.AF_INET, socket.SOCK_STREAM if kind == socket.SOCK_DGRAM else socket.SOCK_DGRAM)
        try:
            t.bind(("127.0.0.1", port))
        except OSError:
            continue
        finally:
            t.close()
        if port not in _used_ports:
            _used_ports.add(port)
            return port
    raise RuntimeError("no free loopback port")


class Child:
    """A child process whose output goes to a log file; stopped with SIGINT, then SIGKILL."""

    def __init__(self, name, argv, log_dir, env=None, cwd=ROOT):
        self.name = name
        self.argv = [str(a) for a in argv]
        self.log_path = Path(log_dir) / f"{name}.log"
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(
            self.argv, stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            cwd=cwd, env=env, start_new_session=True,
        )

    def log(self):
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def alive(self):
        return self.proc.poll() is None

    def stop(self, timeout=5.0):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._log.close()
        return self.proc.returncode

    def tail(self, n=30):
        return "\n".join(self.log().splitlines()[-n:])


class Procs:
    """Starts auv-sitl / auvspeed run for one test and stops everything at its end."""

    def __init__(self, log_dir):
        self.log_dir = Path(log_dir)
        self.children = []

    def sitl(self, links, speedup="max", lockstep=False, extra=(), name="auv-sitl"):
        if not SITL_BIN.exists():
            pytest.fail(f"{SITL_BIN} missing: run `cargo build --release -p auv-sitl -p auvspeed` (tests/run.sh does)")
        argv = [SITL_BIN, "run"]
        for link in links:
            argv += ["--link", link]
        argv += ["--speedup", str(speedup), "--seed", "1"]
        if lockstep:
            argv.append("--lockstep")
        argv += list(extra)
        c = Child(name, argv, self.log_dir)
        self.children.append(c)
        return c

    def companion(self, connect, lockstep=False, extra=(), name="auvspeed", params=None):
        """`params`: {NAME: value} written to a .parm file for `--params` (the rest keep their defaults)."""
        if not COMP_BIN.exists():
            pytest.fail(f"{COMP_BIN} missing: run `cargo build --release -p auv-sitl -p auvspeed` (tests/run.sh does)")
        argv = [COMP_BIN, "run", "--connect", connect, "--observer", COMPANION_OBSERVER]
        if lockstep:
            argv.append("--lockstep")
        if params:
            parm = self.log_dir / f"{name}.parm"
            parm.write_text("".join(f"{k} {v}\n" for k, v in params.items()))
            argv += ["--params", parm]
        argv += list(extra)
        c = Child(name, argv, self.log_dir)
        self.children.append(c)
        return c

    def spawn(self, name, argv, env=None, cwd=ROOT):
        c = Child(name, argv, self.log_dir, env=env, cwd=cwd)
        self.children.append(c)
        return c

    def logs(self):
        return "\n".join(f"--- {c.name} ({' '.join(c.argv)}):\n{c.tail()}" for c in self.children)

    def stop_all(self):
        for c in reversed(self.children):
            c.stop()


@pytest.fixture
def procs(tmp_path, request):
    p = Procs(tmp_path)
    yield p
    p.stop_all()
    rep = getattr(request.node, "rep_call", None)
    if rep is not None and rep.failed:
        sys.stderr.write(f"\n==== child logs of {request.node.name}\n{p.logs()}\n")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, "rep_" + rep.when, rep)


# ---------------------------------------------------------------------------------------- pymavlink


def gcs(port, source_system=255, source_component=190, timeout=10):
    """A pymavlink ground station on `udpin:127.0.0.1:PORT` (the vehicle's `udpout` link), after the
    first vehicle heartbeat."""
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=source_system,
                                   source_component=source_component)
    hb = m.wait_heartbeat(timeout=timeout)
    assert hb is not None, f"want a HEARTBEAT within {timeout} s wall on udpin:127.0.0.1:{port}, got none"
    return m


class SimClock:
    """Simulated time as seen by a pymavlink connection (the latest `time_boot_ms` from (1, 1)), and a
    history of every message received, so a wait can start at a mark set *before* a command was sent
    (the answer and its side effects may arrive in any order)."""

    def __init__(self, m, sysid=1):
        self.m = m
        self.sysid = sysid
        self.ms = None
        self.history = []
        self.dropped = 0  # messages trimmed from the front of `history`: marks stay absolute

    def _read(self, timeout=0.2):
        msg = self.m.recv_match(blocking=True, timeout=timeout)
        if msg is None or msg.get_type() == "BAD_DATA":
            return None
        if msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == 1:
            t = getattr(msg, "time_boot_ms", None)
            if t is not None:
                self.ms = t
        self.history.append(msg)
        if len(self.history) > 100000:
            del self.history[:50000]
            self.dropped += 50000
        return msg

    def mark(self):
        return self.dropped + len(self.history)

    def since(self, mark):
        """Messages received after `mark` (those trimmed meanwhile are gone: a 100 000-message window)."""
        return list(self.history[max(0, mark - self.dropped):])

    @property
    def s(self):
        return None if self.ms is None else self.ms / 1000.0

    def recv(self, types=None, sim_timeout=None, wall_timeout=30.0, cond=None, what=None, after=None):
        """First message of `types` (from anyone, filtered by `cond`) received after mark `after`
        (default: from now on), waiting at most `sim_timeout` simulated seconds (and `wall_timeout` wall
        seconds as a safety net). Fails with "want .., got none (...)".
        """
        types = [types] if isinstance(types, str) else types

        def ok(msg):
            return (types is None or msg.get_type() in types) and (cond is None or cond(msg))

        if after is not None:
            for msg in self.since(after):
                if ok(msg):
                    return msg
        t_wall = time.monotonic() + wall_timeout
        start = self.s
        while True:
            msg = self._read()
            if msg is not None and ok(msg):
                return msg
            if start is None and self.s is not None:
                start = self.s
            if sim_timeout is not None and start is not None and self.s is not None and self.s - start > sim_timeout:
                pytest.fail(f"want {what or types} within {sim_timeout} s simulated, got none "
                            f"(simulated {start:.1f} s -> {self.s:.1f} s)")
            if time.monotonic() > t_wall:
                pytest.fail(f"want {what or types} within {wall_timeout} s wall, got none "
                            f"(simulated time {start} -> {self.s})")

    def wait_sim(self, seconds, wall_timeout=60.0):
        """Let `seconds` of simulated time pass, returning every message seen meanwhile."""
        seen = []
        t_wall = time.monotonic() + wall_timeout
        while self.s is None:
            self._read()
            assert time.monotonic() < t_wall, "want vehicle telemetry with time_boot_ms, got none"
        start = self.s
        while self.s - start < seconds:
            msg = self._read()
            if msg is not None:
                seen.append(msg)
            assert time.monotonic() < t_wall, (
                f"want {seconds} s simulated within {wall_timeout} s wall, got {self.s - start:.1f} s")
        return seen


def command_ack(clock, command, sim_timeout=None, wall_timeout=5.0, after=None):
    return clock.recv("COMMAND_ACK", sim_timeout=sim_timeout, wall_timeout=wall_timeout, after=after,
                      cond=lambda a: a.command == command, what=f"COMMAND_ACK for command {command}")


def upload_wpl(m, clock, path=MISSION):
    """Upload a QGC WPL file the way a typical script does: MISSION_COUNT, then answer both
    MISSION_REQUEST and MISSION_REQUEST_INT with the loader's items, until MISSION_ACK."""
    from pymavlink import mavwp

    wp = mavwp.MAVWPLoader(target_system=m.target_system, target_component=m.target_component)
    n = wp.load(str(path))
    m.waypoint_count_send(wp.count())
    requested = []
    while True:
        msg = clock.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], wall_timeout=5.0,
                         cond=lambda x: x.get_srcComponent() == 1, what="MISSION_REQUEST(_INT)/MISSION_ACK")
        if msg.get_type() == "MISSION_ACK":
            return wp, n, requested, msg
        requested.append((msg.get_type(), msg.seq))
        item = wp.wp(msg.seq)
        item.target_system, item.target_component = m.target_system, m.target_component
        m.mav.send(item)


def table1_points(path=MISSION):
    """Table 1 of the paper from the WPL file: items 1..16 as (lat°, lon°, relative alt m)."""
    rows = [line.split("\t") for line in Path(path).read_text().splitlines()[1:] if line.strip()]
    return [(float(r[8]), float(r[9]), float(r[10])) for r in rows if int(r[0]) >= 1]


class Tap:
    """A pymavlink GCS on its own vehicle link, read by a background thread while an asyncio client
    (MAVSDK) drives the vehicle: gives the simulated clock and the raw MISSION_* traffic."""

    # kept whole, whatever the traffic (the clock's history is a window: in lockstep the companion's
    # NAMED_VALUE_FLOATs alone are ~10^5 messages per mission)
    KEEP = ("MISSION_ITEM_REACHED", "MISSION_CURRENT", "STATUSTEXT", "HEARTBEAT")

    def __init__(self, port):
        import threading

        self.m = gcs(port)
        self.clock = SimClock(self.m)
        self.kept = []  # (absolute index, message)
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._pump, daemon=True)
        self._th.start()

    def _pump(self):
        while not self._stop.is_set():
            msg = self.clock._read(0.1)
            if msg is not None and msg.get_type() in self.KEEP:
                self.kept.append((self.clock.mark(), msg))

    def mark(self):
        return self.clock.mark()

    def since(self, mark, mtype):
        return [x for i, x in list(self.kept) if i > mark and x.get_type() == mtype]

    def close(self):
        self._stop.set()
        self._th.join(2)
        self.m.close()

    def check_mission_done(self, mark, last_seq):
        """MISSION_ITEM_REACHED in order up to `last_seq` and MISSION_CURRENT COMPLETE after `mark`."""
        seqs = [x.seq for x in self.since(mark, "MISSION_ITEM_REACHED")]
        assert seqs and seqs[-1] == last_seq and seqs == sorted(set(seqs)), \
            f"want MISSION_ITEM_REACHED in order up to {last_seq}, got {seqs}"
        done = [x for x in self.since(mark, "MISSION_CURRENT") if x.mission_state == 5]
        assert done, "want MISSION_CURRENT mission_state COMPLETE (5) on the wire"
        return seqs


def check_companion_flew(sitl_log):
    """From the vehicle's log: the companion's setpoints were reported live, and never stale or
    flapping until the mission completed, i.e. the companion, not the vehicle's fallback, set the speed."""
    lines = sitl_log.splitlines()
    end = next((k for k, t in enumerate(lines) if "mission complete at" in t), None)
    assert end is not None, "want 'mission complete at' in the vehicle's log"
    flown = lines[:end]
    assert any("companion speed setpoints live" in t for t in flown), "want 'companion speed setpoints live' in the log"
    bad = [t for t in flown if "setpoints stale" in t or "setpoints flapping" in t]
    assert not bad, f"want the companion's setpoints live for the whole mission, got {bad[:3]}"
