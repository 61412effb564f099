#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! auv-sitl run from a folder outside the repository: the shipped vehicle file is
//! found in the source tree when it is the default, a typed path is taken as typed.

use std::io::Write;
use std::process::{Command, Stdio};

fn elsewhere() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("auv-sitl-elsewhere-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn xdot(dir: &std::path::Path, args: &[&str]) -> (bool, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_auv-sitl"))
        .arg("xdot")
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(b"").unwrap();
    let out = child.wait_with_output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn the_default_vehicle_file_is_found_outside_the_repository_and_a_typed_one_is_not() {
    let d = elsewhere();
    let (ok, stderr) = xdot(&d, &[]);
    assert!(ok, "{stderr}");
    let (ok, stderr) = xdot(&d, &["--vehicle", "params/vehicles/nps_auv.toml"]);
    assert!(!ok);
    assert!(stderr.contains("params/vehicles/nps_auv.toml: No such file"), "{stderr}");
    assert_eq!(stderr.matches("params/vehicles/nps_auv.toml").count(), 1, "{stderr}");
    std::fs::remove_dir_all(&d).ok();
}
