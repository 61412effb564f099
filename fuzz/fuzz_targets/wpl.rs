//! QGC WPL 110 mission text (auv-sitl's `--mission` parser) → mission items, validated as the vehicle
//! validates `--mission`. Invariants: seq is the item's index; the items printed back as a WPL file
//! parse to the same items (lat/lon within the 1e-7° the parser truncates to, everything else exact;
//! the f32 fields are printed as f64, which reads back exactly).
#![no_main]

use std::fmt::Write;

use auv_sitl::mission::{MissionItem, MissionLimits, mission_id};
use auv_sitl::vehicle::wpl::parse_wpl;
use libfuzzer_sys::fuzz_target;

fn print(items: &[MissionItem]) -> String {
    let mut s = String::from("QGC WPL 110\n");
    for it in items {
        let _ = writeln!(
            s,
            "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}",
            it.seq,
            u8::from(it.current),
            it.frame,
            it.command,
            f64::from(it.param1),
            f64::from(it.param2),
            f64::from(it.param3),
            f64::from(it.param4),
            f64::from(it.x) * 1e-7,
            f64::from(it.y) * 1e-7,
            f64::from(it.z),
            u8::from(it.autocontinue)
        );
    }
    s
}

fn same_f32(a: f32, b: f32) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(items) = parse_wpl(text) else { return };
    let limits = MissionLimits::default();
    for (i, it) in items.iter().enumerate() {
        assert_eq!(usize::from(it.seq), i);
        let _ = it.validate(&limits);
    }
    let _ = mission_id(&items);
    let printed = print(&items);
    let back = parse_wpl(&printed).unwrap_or_else(|e| panic!("printed mission does not parse: {e}\n{printed}"));
    assert_eq!(back.len(), items.len());
    for (a, b) in items.iter().zip(&back) {
        assert_eq!((a.seq, a.frame, a.command, a.current, a.autocontinue), (b.seq, b.frame, b.command, b.current, b.autocontinue));
        for (x, y) in [(a.param1, b.param1), (a.param2, b.param2), (a.param3, b.param3), (a.param4, b.param4), (a.z, b.z)] {
            assert!(same_f32(x, y), "{x} printed, {y} read back\n{printed}");
        }
        assert!((i64::from(a.x) - i64::from(b.x)).abs() <= 1 && (i64::from(a.y) - i64::from(b.y)).abs() <= 1, "{a:?} vs {b:?}");
    }
});
