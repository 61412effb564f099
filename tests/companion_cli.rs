#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! `auvspeed run` refusing a link it cannot use, as a process: it must exit non-zero with a message
//! naming the address, not retry forever.

use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Runs `auvspeed run ARGS`; panics if it has not exited within `within` (it is killed then).
fn run_bounded(args: &[&str], within: Duration) -> Output {
    run_bounded_in(env!("CARGO_MANIFEST_DIR"), args, within)
}

/// [`run_bounded`] from the working directory `dir`.
fn run_bounded_in(dir: impl AsRef<std::path::Path>, args: &[&str], within: Duration) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_auvspeed"))
        .arg("run")
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("auvspeed starts");
    let t0 = Instant::now();
    while child.try_wait().expect("try_wait").is_none() {
        if t0.elapsed() > within {
            let _ = child.kill();
            let out = child.wait_with_output().expect("output");
            panic!("auvspeed run {args:?} still running after {within:?}; stderr:\n{}", String::from_utf8_lossy(&out.stderr));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    child.wait_with_output().expect("output")
}

#[test]
fn a_udpin_port_in_use_stops_the_start_naming_the_address() {
    let taken = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let url = format!("udpin:{}", taken.local_addr().unwrap());
    let out = run_bounded(&["--connect", &url, "--observer", "ts-pole-shift"], Duration::from_secs(30));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "exit status {:?}; stderr:\n{stderr}", out.status);
    assert!(stderr.contains(&format!("auvspeed run: cannot open {url}:")), "{stderr}");
    assert!(stderr.to_ascii_lowercase().contains("in use"), "{stderr}");
    assert!(!stderr.contains("retrying"), "no retry: {stderr}");
}

#[test]
fn port_0_as_a_destination_is_refused() {
    for url in ["udpout:127.0.0.1:0", "tcpout:127.0.0.1:0"] {
        let out = run_bounded(&["--connect", url], Duration::from_secs(30));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{url}: {stderr}");
        assert!(stderr.contains(&format!("link `{url}`: port 0 is no destination")), "{stderr}");
    }
}

/// A folder outside the repository.
fn elsewhere(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("auvspeed-elsewhere-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn outside_the_repository_the_shipped_defaults_are_found_and_a_typed_path_is_taken_as_typed() {
    let d = elsewhere("run");
    // the defaults (vehicle, gains of the `ts` observer) load: the start goes on to the link
    let taken = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let url = format!("udpin:{}", taken.local_addr().unwrap());
    let out = run_bounded_in(&d, &["--connect", &url], Duration::from_secs(30));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains(&format!("auvspeed run: cannot open {url}:")), "the observer loaded from the source tree: {stderr}");
    // a typed relative path is not looked up elsewhere, and the error names it once
    let out = run_bounded_in(&d, &["--connect", &url, "--vehicle", "params/vehicles/nps_auv.toml"], Duration::from_secs(30));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("auvspeed run: observer: params/vehicles/nps_auv.toml: No such file"), "{stderr}");
    assert_eq!(stderr.matches("params/vehicles/nps_auv.toml").count(), 1, "the path once: {stderr}");
    // `design --check` reads the shipped vehicle and gains files
    let out = Command::new(env!("CARGO_BIN_EXE_auvspeed")).args(["design", "--check"]).current_dir(&d).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    std::fs::remove_dir_all(&d).ok();
}
