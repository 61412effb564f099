//! `.parm` text (auv-mavlink's parser, as `auvspeed run --params` and the vehicle's parameter files
//! read it) → parsed entries, then applied to the companion's and the vehicle's parameter sets.
//! Invariants: a parsed entry is a valid name with a finite value, names are unique; a set a file was
//! applied to prints (`to_parm_string`) as a file that applies back to the same values, bit for bit.
#![no_main]

use auv_mavlink::ParamSet;
use auv_mavlink::parm::parse_parm;
use libfuzzer_sys::fuzz_target;

fn round_trip(mut set: ParamSet, fresh: ParamSet, text: &str) {
    if set.apply_parm_str(text, "fuzz").is_err() {
        return;
    }
    let printed = set.to_parm_string();
    let mut back = fresh;
    back.apply_parm_str(&printed, "printed").unwrap_or_else(|e| panic!("the printed set does not load: {e}\n{printed}"));
    for ((d, a), (_, b)) in set.iter().zip(back.iter()) {
        assert_eq!(a.to_bits(), b.to_bits(), "{}: {a} printed, {b} read back", d.name);
    }
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(entries) = parse_parm(text, "fuzz") {
        let mut names = std::collections::HashSet::new();
        for e in &entries {
            assert!(e.value.is_finite(), "{e:?}");
            assert!((1..=16).contains(&e.name.len()), "{e:?}");
            assert!(names.insert(e.name.clone()), "{} twice", e.name);
        }
    }
    round_trip(auvspeed::params::defaults(), auvspeed::params::defaults(), text);
    round_trip(auv_sitl::autopilot::params::defaults(), auv_sitl::autopilot::params::defaults(), text);
});
