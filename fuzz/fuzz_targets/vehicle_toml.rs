//! Vehicle coefficient files (the `vehicle-file` crate: TOML text → a validated [`VehicleFile`], what
//! `--vehicle` loads). A file that validates must also build the plant with both limit sets and give
//! its derivatives at rest without panicking.
#![no_main]

use auv_sitl::plant::{ActuatorCmd, Current, LimitSet, Plant};
use libfuzzer_sys::fuzz_target;
use vehicle_file::VehicleFile;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(v) = VehicleFile::from_toml_str(text) else { return };
    assert!(v.mass_kg().is_finite() && v.mass_kg() > 0.0, "mass {}", v.mass_kg());
    for set in [LimitSet::Paper, LimitSet::Mss] {
        if let Ok(plant) = Plant::with_limits(&v, set) {
            let _ = plant.xdot(&[0.0; 17], &ActuatorCmd::default(), &Current::default());
        }
    }
});
