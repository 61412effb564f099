#!/usr/bin/env python3
"""Seeds for `companion_frames` on the DVL path (byte 0 output bits = 3: SPD_VEL_SRC 1, SPD_AID 1).

The demo's tlogs (fuzz/seeds.py) carry no DVL ODOMETRY to the companion, and a fuzzer does not
find a CRC-valid ODOMETRY by mutation, so these are written frame by frame: ATTITUDE at 50 Hz from
(1, 1) and, every 200 ms, a bottom-track ODOMETRY from (1, 158) as auv-sitl's DVL sends it
(LOCAL_FRD / BODY_FRD, quality 100, or -1 with bottom lock lost), and in one seed its water track
(estimator_type NAIVE). Standard library only: MAVLink 2 framing and the X.25 CRC by hand.

    python3 fuzz/seeds_dvl.py fuzz/corpus/companion_frames
"""
import hashlib
import math
import struct
import sys
from pathlib import Path

CRC_EXTRA = {30: 39, 331: 91}


def x25(data, crc=0xFFFF):
    for b in data:
        t = b ^ (crc & 0xFF)
        t = (t ^ (t << 4)) & 0xFF
        crc = ((crc >> 8) ^ (t << 8) ^ (t << 3) ^ (t >> 4)) & 0xFFFF
    return crc


def frame(seq, sysid, compid, msgid, payload):
    payload = payload.rstrip(b"\0") or b"\0"  # MAVLink 2 trims trailing zeros (one byte stays)
    hdr = struct.pack("<BBBBBBB", len(payload), 0, 0, seq & 0xFF, sysid, compid, msgid & 0xFF) + bytes(
        [(msgid >> 8) & 0xFF, (msgid >> 16) & 0xFF]
    )
    crc = x25(bytes([CRC_EXTRA[msgid]]), x25(hdr + payload))
    return b"\xfd" + hdr + payload + struct.pack("<H", crc)


def attitude(t_ms, yaw):
    return struct.pack("<I6f", t_ms, 0.0, -0.02, yaw, 0.0, 0.0, 0.001)


def odometry(t_us, v, quality, naive):
    # wire order: time_usec, x y z, q[4], vx vy vz, rates, pose_covariance[21],
    # velocity_covariance[21], frame_id, child_frame_id; extensions: reset_counter, estimator_type, quality
    cov = [float("nan")] * 21
    vcov = [0.0] * 21
    vcov[0] = vcov[6] = vcov[11] = 1e-4
    return struct.pack(
        "<Q3f4f3f3f21f21fBBBBb",
        t_us, 0.0, 0.0, 0.0, float("nan"), 0.0, 0.0, 0.0, *v, float("nan"), float("nan"), float("nan"),
        *cov, *vcov, 20, 12, 3, 1 if naive else 0, quality,
    )


def seed(cfg, seconds, lost_from, water):
    out = bytearray([cfg])
    seq = 0
    for k in range(int(seconds * 50)):
        t_ms = 1000 + 20 * k
        frames = [frame(seq, 1, 1, 30, attitude(t_ms, 0.3 + 0.01 * math.sin(k / 50)))]
        seq += 1
        if k % 10 == 0:
            lost = t_ms >= lost_from
            v = (2.0, 0.05, 0.01)
            frames.append(frame(seq, 1, 158, 331, odometry(t_ms * 1000, v, -1 if lost else 100, False)))
            seq += 1
            if water and lost:
                frames.append(frame(seq, 1, 158, 331, odometry(t_ms * 1000, (1.8, -0.2, 0.0), 100, True)))
                seq += 1
        for f in frames:
            out += bytes([0x10 | 1, len(f)]) + f  # 25 ms on, the timer, then the frame
    return bytes(out)


def main():
    d = Path(sys.argv[1] if len(sys.argv) > 1 else "fuzz/corpus/companion_frames")
    d.mkdir(parents=True, exist_ok=True)
    for cfg, water in [(0x0C, False), (0x0D, True), (0x1C, True)]:  # switching / preview, lockstep
        data = seed(cfg, 4.0, 3000, water)
        name = hashlib.sha1(data).hexdigest()[:16]
        (d / name).write_bytes(data)
        print(d / name, len(data))


if __name__ == "__main__":
    main()
