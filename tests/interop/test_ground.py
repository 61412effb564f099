"""The user examples in tests/ground/ run against the SITL, so they never rot."""

import os
import subprocess
import sys

import pytest

from conftest import GROUND, ROOT, free_port


def run_example(procs, script, url, vport_link, extra=(), timeout=120):
    procs.sitl([vport_link], speedup="max")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.run([sys.executable, str(GROUND / script), url, *extra], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=timeout)
    out = p.stdout + p.stderr
    assert p.returncode == 0, f"{script}: want exit 0, got {p.returncode}:\n{out[-3000:]}"
    return out


def test_pymavlink_example(procs):
    port = free_port()
    out = run_example(procs, "pymavlink_mission.py", f"udpin:127.0.0.1:{port}", f"udpout:127.0.0.1:{port}")
    for want in ("connected to system 1", "mission accepted", "armed", "reached item 16/16", "mission complete"):
        assert want in out, f"pymavlink_mission.py: want {want!r} in its output, got:\n{out[-3000:]}"
    reached = [line for line in out.splitlines() if "reached item" in line]
    assert len(reached) == 16, f"want 16 'reached item' lines, got {len(reached)}:\n{out[-3000:]}"


def test_mavsdk_example(procs):
    pytest.importorskip("mavsdk.mission")  # the 3.x API
    port = free_port()
    out = run_example(procs, "mavsdk_mission.py", f"udpin://127.0.0.1:{port}", f"udpout:127.0.0.1:{port}",
                      extra=["--grpc-port", str(free_port())])
    for want in ("connected", "uploaded 16 mission items", "armed", "progress 16/16", "mission complete"):
        assert want in out, f"mavsdk_mission.py: want {want!r} in its output, got:\n{out[-3000:]}"
