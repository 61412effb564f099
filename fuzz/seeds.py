#!/usr/bin/env python3
"""Writes the seed corpora of fuzz/corpus/ (docs/fuzzing.md) from real traffic and the repo's files.

    fuzz/seeds.py RUN_DIR...

Each RUN_DIR is the output of one `auvspeed demo` run (out/<strategy>/): its vehicle.tlog (records of an
8-byte big-endian timestamp in µs, low 2 bits the link, 3 = sent by the vehicle, then one raw frame)
and truth.csv. From them:

- vehicle_stream: windows of the frames the vehicle received (companion on link 0, ground station on
  link 1), as the target's records `[tag][len][bytes]` (tag = endpoint, bit 7 = one control period
  when 20 ms of the tlog's time have passed);
- companion_frames: windows of the frames the vehicle sent and forwarded (what the companion reads),
  as records with the tlog's time steps in the tag (units of 25 ms, bit 4 = the timer);
- xdot_rows: truth-log rows as `auv-sitl xdot` input rows (17 states, the demands, the current).

parm, wpl and vehicle_toml seeds come from params/ (and a few hand-written variants of the forms
the parsers accept). Deterministic: the same inputs give the same files (names are content hashes).
"""

import hashlib
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
CORPUS = ROOT / "fuzz" / "corpus"
WINDOW_BYTES = 3500  # below libFuzzer's default -max_len of 4096


def frames(tlog):
    """(time_us, link, frame bytes) of a tlog, up to the first record that does not parse."""
    d = tlog.read_bytes()
    i = 0
    while i + 8 < len(d):
        ts = int.from_bytes(d[i : i + 8], "big")
        j = i + 8
        if d[j] == 0xFD and j + 10 <= len(d):
            n = 12 + d[j + 1] + (13 if d[j + 2] & 1 else 0)
        elif d[j] == 0xFE and j + 6 <= len(d):
            n = 8 + d[j + 1]
        else:
            return
        if j + n > len(d):
            return
        yield ts & ~3, ts & 3, d[j : j + n]
        i = j + n


def msgid(f):
    return int.from_bytes(f[7:10], "little") if f[0] == 0xFD else f[5]


def records(items):
    """`[tag][len][bytes]` records, frames longer than 255 bytes split in two (the scanners resume)."""
    out = bytearray()
    for tag, f in items:
        while True:
            chunk, f = f[:255], f[255:]
            out += bytes([tag, len(chunk)]) + chunk
            if not f:
                break
    return bytes(out)


def windows(seq, starts, budget=WINDOW_BYTES):
    """Consecutive runs of `seq` from each start index, each at most `budget` bytes of frames."""
    for s in starts:
        w, size = [], 0
        for item in seq[s:]:
            size += len(item[-1]) + 2
            if size > budget:
                break
            w.append(item)
        if w:
            yield w


def starts_for(seq, rare_ids, spread):
    """The first frame, `spread` evenly spaced ones, and the first frame of each rare message id."""
    picks = {0} | {k * len(seq) // (spread + 1) for k in range(1, spread + 1)}
    seen = set()
    for k, item in enumerate(seq):
        m = msgid(item[-1])
        if m in rare_ids and m not in seen:
            seen.add(m)
            picks.add(max(0, k - 2))
    return sorted(picks)


def write(target, data):
    d = CORPUS / target
    d.mkdir(parents=True, exist_ok=True)
    (d / hashlib.sha1(data).hexdigest()[:16]).write_bytes(data)


def vehicle_seeds(tlog):
    rx = [(t, link, f) for t, link, f in frames(tlog) if link != 3]
    counts = {}
    for _, _, f in rx:
        counts[msgid(f)] = counts.get(msgid(f), 0) + 1
    rare = {m for m, n in counts.items() if n < 50}
    for w in windows(rx, starts_for(rx, rare, 6)):
        items, last = [], w[0][0]
        for t, link, f in w:
            tag = link & 3
            if t - last >= 20_000:
                tag |= 0x80
                last = t
            items.append((tag, f))
        # two endpoints (companion link 0, ground station link 1), unsigned, not lockstep
        write("vehicle_stream", bytes([1]) + records(items))


def companion_seeds(tlog, config):
    seen = [(t, link, f) for t, link, f in frames(tlog) if link in (1, 3)]
    counts = {}
    for _, _, f in seen:
        counts[msgid(f)] = counts.get(msgid(f), 0) + 1
    rare = {m for m, n in counts.items() if n < 50}
    for w in windows(seen, starts_for(seen, rare, 6)):
        items, last = [], w[0][0]
        for t, _, f in w:
            steps = min(15, (t - last) // 25_000)
            last += steps * 25_000
            items.append((steps | (0x10 if steps else 0), f))
        write("companion_frames", bytes([config]) + records(items))


def xdot_seeds(truth):
    lines = truth.read_text().splitlines()
    head = lines[0].split(",")
    col = {n: k for k, n in enumerate(head)}
    states = ["u", "v", "w", "p", "q", "r", "x", "y", "z", "phi", "theta", "psi", "delta_r", "delta_s", "delta_bp", "delta_bs", "n_rpm"]
    rows = []
    for line in lines[1 :: max(1, len(lines) // 40)]:
        f = line.split(",")
        row = [f[col[s]] for s in states] + [f[col["delta_r_cmd"]], f[col["delta_s_cmd"]], "0", "0", f[col["n_cmd_rpm"]], "0.25", "0", "0"]
        rows.append(",".join(row))
    for k in range(0, len(rows), 8):
        write("xdot_rows", bytes([k // 8 % 4]) + ("\n".join(rows[k : k + 8]) + "\n").encode())


def file_seeds():
    parm = (ROOT / "params/speed.parm").read_text()
    write("parm", parm.encode())
    write("parm", b"SPD_CRUISE,1.5\n# Mission Planner form\nspd_ctrl_hz 50 # trailing comment\n\n\tSPD_NVF_HZ\t10\n")
    write("parm", b"CRUISE_SPEED 1.8\nSP_TIMEOUT_S 0.5\n")
    for k, line in enumerate(l for l in parm.splitlines() if l and not l.startswith("#")):
        if k % 8 == 0:
            write("parm", (line + "\n").encode())

    wpl = (ROOT / "params/missions/adcp_sss.waypoints").read_text()
    write("wpl", wpl.encode())
    lines = wpl.splitlines()
    write("wpl", ("\n".join(lines[:3]) + "\n").encode())
    write("wpl", "QGC WPL 110\n0 1 0 16 0 0 0 0 36.8 -121.9 0 1\n1 0 3 178 1 1.5 -1 0 0 0 NaN 1\n".encode())

    toml = (ROOT / "params/vehicles/nps_auv.toml").read_text()
    write("vehicle_toml", toml.encode())
    write("vehicle_toml", "\n".join(l for l in toml.splitlines() if not l.lstrip().startswith("#")).encode())

    names = "u,v,w,p,q,r,x,y,z,phi,theta,psi,delta_r,delta_s,delta_bp,delta_bs,n_rpm,delta_r_cmd,delta_s_cmd,delta_bp_cmd,delta_bs_cmd,n_cmd_rpm,Vc_mps,betaVc_rad,wc_mps"
    trim = "1.8849555921538759,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,1500,0,0,0,0,1500,0,0,0"
    write("xdot_rows", bytes([2]) + f"{names}\n{trim}\n\n# comment\n{trim.replace(',', '  ')}\n".encode())
    write("xdot_rows", bytes([1]) + f"{trim}\n1,2,3\n{trim.replace('1500', 'nan', 1)}\n".encode())


def main(runs):
    file_seeds()
    for k, run in enumerate(map(pathlib.Path, runs)):
        tlog = run / "vehicle.tlog"
        if tlog.exists():
            vehicle_seeds(tlog)
            # sysid given, lockstep, T-S observer; the strategy and output mode vary with the run
            companion_seeds(tlog, 0x30 | (k % 4) | ((k % 3) << 2))
        truth = run / "truth.csv"
        if truth.exists():
            xdot_seeds(truth)
    for d in sorted(CORPUS.iterdir()):
        files = list(d.iterdir())
        print(f"{d.name}: {len(files)} files, {sum(f.stat().st_size for f in files)} bytes")


if __name__ == "__main__":
    main(sys.argv[1:])
