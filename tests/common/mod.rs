//! What several integration tests share: the short mission (north 160 m diving to 20 m, a 90° turn
//! to starboard, east 120 m, a 90° turn to port, up to the surface), written as a QGC WPL file.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)] // each test crate uses a part

pub mod proxy;

use std::path::{Path, PathBuf};

use auv_sitl::mission::MissionItem;
use auv_sitl::sim::DEFAULT_HOME;

/// North, east, depth [m] of waypoints 1…6 (0 is the home item).
pub const POINTS: [[f64; 3]; 6] =
    [[0.0, 0.0, 0.0], [60.0, 0.0, 0.0], [160.0, 0.0, 20.0], [160.0, 120.0, 20.0], [240.0, 120.0, 20.0], [340.0, 120.0, 0.0]];

/// Writes the short mission to `path`.
pub fn write_mission(path: &Path) {
    let mut s = String::from("QGC WPL 110\n");
    s.push_str(&format!("0\t1\t0\t16\t0\t0\t0\t0\t{:.8}\t{:.8}\t0.000000\t1\n", DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg));
    for (i, p) in POINTS.iter().enumerate() {
        let (lat, lon) = DEFAULT_HOME.to_lat_lon(p[0], p[1]);
        s.push_str(&format!("{}\t0\t3\t16\t0\t0\t0\t0\t{lat:.8}\t{lon:.8}\t{:.6}\t1\n", i + 1, -p[2]));
    }
    std::fs::write(path, s).expect("write mission");
}

/// The short mission's items, through a file `name` in the test's temporary folder.
pub fn short_mission(name: &str) -> Vec<MissionItem> {
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    write_mission(&path);
    auv_sitl::vehicle::wpl::load_wpl(&path).unwrap()
}

/// This process's resident set size, kB (`/proc/self/status`; vehicle and companion run in-process).
pub fn vm_rss_kb() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    let line = status.lines().find(|l| l.starts_with("VmRSS:")).expect("VmRSS line");
    line.split_whitespace().nth(1).and_then(|v| v.parse().ok()).expect("VmRSS in kB")
}

/// Column `name` of the vehicle's truth rows (`auv_sitl::sim::LOG_HEADER`).
pub fn truth_col(rows: &[auv_sitl::sim::TruthRow], name: &str) -> Vec<f64> {
    let i = auv_sitl::sim::LOG_HEADER.split(',').position(|c| c == name).expect("truth column");
    rows.iter().map(|r| r.0[i]).collect()
}
