//! `auv-sitl xdot` input rows (CSV or whitespace-separated, header, comments) through the NPS AUV
//! plant. The first byte picks the options (bit 0: `--keep-going`, bit 1: `--mss-limits`); the rest is
//! the input text. Invariants: at most one output line per input line; every output line but the
//! header has 17 numbers (or `NaN`).
#![no_main]

use std::sync::OnceLock;

use auv_sitl::plant::xdot::xdot_rows;
use auv_sitl::plant::{LimitSet, Plant};
use libfuzzer_sys::fuzz_target;
use vehicle_file::VehicleFile;

fn plants() -> &'static [Plant; 2] {
    static P: OnceLock<[Plant; 2]> = OnceLock::new();
    P.get_or_init(|| {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../params/vehicles/nps_auv.toml");
        let v = VehicleFile::load(std::path::Path::new(path)).expect("params/vehicles/nps_auv.toml");
        [Plant::with_limits(&v, LimitSet::Paper).expect("plant"), Plant::with_limits(&v, LimitSet::Mss).expect("plant")]
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((&opts, text)) = data.split_first() else { return };
    let keep_going = opts & 1 != 0;
    let plant = &plants()[usize::from(opts >> 1 & 1)];
    let mut out = Vec::new();
    let r = xdot_rows(plant, keep_going, text, &mut out);
    let out = String::from_utf8(out).expect("xdot writes UTF-8");
    for line in out.lines() {
        if line.starts_with("u_dot,") {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        assert_eq!(fields.len(), 17, "{line}");
        for f in fields {
            assert!(f == "NaN" || f.parse::<f64>().is_ok(), "`{f}` in {line}");
        }
    }
    let rows_in = text.split(|b| *b == b'\n').count();
    assert!(out.lines().count() <= rows_in, "{} lines out for {rows_in} in", out.lines().count());
    if r.is_ok() {
        assert!(out.is_empty() || out.ends_with('\n'));
    }
});
