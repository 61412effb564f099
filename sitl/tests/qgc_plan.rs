#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! `auv-sitl --mission` with a QGroundControl `.plan`, as a process: the shipped
//! ADCP/SSS mission as .plan flies the same trajectory as the .waypoints (same state hash after 300 s
//! of simulated time on the vehicle's own speed control), and a ComplexItem stops the start naming
//! the file and the item.

use std::process::Command;

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

fn sitl(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_auv-sitl")).args(args).current_dir(ROOT).output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn state_hash(mission: &str) -> String {
    let (ok, stderr) = sitl(&["--mission", mission, "--start-mission", "--duration-s", "300", "--speedup", "max"]);
    assert!(ok, "{stderr}");
    let at = stderr.find("state hash ").unwrap_or_else(|| panic!("no state hash: {stderr}"));
    stderr[at..at + 27].to_string()
}

#[test]
fn the_plan_and_the_waypoints_fly_the_same_and_a_complex_item_is_refused() {
    assert_eq!(state_hash("params/missions/adcp_sss.plan"), state_hash("params/missions/adcp_sss.waypoints"));
    let d = std::env::temp_dir().join(format!("auv-sitl-qgc-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let bad = d.join("survey.plan");
    let json = std::fs::read_to_string(format!("{ROOT}/params/missions/adcp_sss.plan")).unwrap();
    std::fs::write(
        &bad,
        json.replacen("\"SimpleItem\"", "\"ComplexItem\", \"complexItemType\": \"survey\"", 2).replacen(
            "\"ComplexItem\"",
            "\"SimpleItem\"",
            1,
        ),
    )
    .unwrap();
    let (ok, stderr) = sitl(&["--mission", &bad.display().to_string(), "--duration-s", "1", "--speedup", "max"]);
    assert!(!ok, "{stderr}");
    assert!(stderr.contains(&format!("{}: mission.items[1]: a ComplexItem (`survey`)", bad.display())), "{stderr}");
    std::fs::remove_dir_all(&d).ok();
}
