//! SERVO_OUTPUT_RAW scaling: how the vehicle (`auv-sitl`) encodes its actuators as servo pulses and how
//! the companion (`auvspeed`) decodes them back into τ = [X_prop, δr, δs]. One module, both directions,
//! so the two ends cannot drift apart (`docs/mavlink.md`, `sitl/src/vehicle/mod.rs` § SERVO_OUTPUT_RAW):
//!
//! | channel | quantity | pulse [µs] |
//! |---|---|---|
//! | servo1 | rudder δr | `1500 + 500·δr/30°` (1000 = −30°, 2000 = +30°) |
//! | servo2 | stern plane δs | `1500 + 500·δs/30°` |
//! | servo3 | propeller thrust T | `1000 + 1000·T/2000 N` (1000 = 0 N, 2000 = 2000 N) |
//! | servo4 | shaft speed n | `1000 + n/5` (n in rpm; diagnostics only, not decoded) |
//!
//! Encoding rounds and clamps to 1000..2000 µs (a non-finite value gives the neutral 1500 µs).
//! Decoding refuses pulses outside 1000..2000 µs (0 = channel unused) with a [`ServoError`] naming the
//! field. The arithmetic is written once here, in the order both programs used before, so the floats
//! are bit for bit what they were.

/// The fin deflection at ±500 µs from neutral (30°).
pub const FIN_FULL_SCALE_RAD: f64 = std::f64::consts::PI / 6.0;
/// The thrust at servo3 = 2000 µs [N].
pub const THRUST_FULL_SCALE_N: f64 = 2000.0;
/// The pulse range every channel is clamped to (encoding) and checked against (decoding) [µs].
pub const PULSE_MIN_US: u16 = 1000;
/// See [`PULSE_MIN_US`].
pub const PULSE_MAX_US: u16 = 2000;
/// The pulse of a non-finite value, and of zero fin deflection [µs].
pub const PULSE_NEUTRAL_US: u16 = 1500;

/// A servo pulse [µs] within 1000..2000, rounded; neutral (1500) for a non-finite value.
pub fn clamp_pulse(v: f64) -> u16 {
    if v.is_finite() { v.round().clamp(f64::from(PULSE_MIN_US), f64::from(PULSE_MAX_US)) as u16 } else { PULSE_NEUTRAL_US }
}

/// servo1 / servo2: a fin deflection [rad] as a pulse [µs].
pub fn fin_to_pulse(rad: f64) -> u16 {
    clamp_pulse(1500.0 + 500.0 * rad / FIN_FULL_SCALE_RAD)
}

/// servo3: a propeller thrust [N] as a pulse [µs].
pub fn thrust_to_pulse(thrust_n: f64) -> u16 {
    clamp_pulse(1000.0 + 1000.0 * thrust_n / THRUST_FULL_SCALE_N)
}

/// servo4: a shaft speed [rpm] as a pulse [µs].
pub fn shaft_to_pulse(rpm: f64) -> u16 {
    clamp_pulse(1000.0 + rpm / 5.0)
}

/// servo1 / servo2 back to a fin deflection [rad] (no range check: see [`decode_actuators`]).
pub fn pulse_to_fin(us: u16) -> f64 {
    (f64::from(us) - 1500.0) / 500.0 * FIN_FULL_SCALE_RAD
}

/// servo3 back to a thrust [N] (no range check: see [`decode_actuators`]).
pub fn pulse_to_thrust(us: u16) -> f64 {
    (f64::from(us) - 1000.0) / 1000.0 * THRUST_FULL_SCALE_N
}

/// A SERVO_OUTPUT_RAW channel outside 1000..2000 µs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("SERVO_OUTPUT_RAW.{field} = {value} µs (expected 1000..2000)")]
pub struct ServoError {
    /// The field name as in the message (`servo1_raw` ...).
    pub field: &'static str,
    /// The pulse received [µs].
    pub value: u16,
}

/// The actuators decoded from servo1..3.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuators {
    /// Propeller thrust X_prop [N] (servo3).
    pub thrust_n: f64,
    /// Rudder δr [rad] (servo1).
    pub rudder_rad: f64,
    /// Stern plane δs [rad] (servo2).
    pub stern_plane_rad: f64,
}

/// Decodes servo1 (rudder), servo2 (stern plane), servo3 (thrust) [µs]; the first channel outside
/// 1000..2000 µs is refused by name.
pub fn decode_actuators(servo1: u16, servo2: u16, servo3: u16) -> Result<Actuators, ServoError> {
    for (field, value) in [("servo1_raw", servo1), ("servo2_raw", servo2), ("servo3_raw", servo3)] {
        if !(PULSE_MIN_US..=PULSE_MAX_US).contains(&value) {
            return Err(ServoError { field, value });
        }
    }
    Ok(Actuators { thrust_n: pulse_to_thrust(servo3), rudder_rad: pulse_to_fin(servo1), stern_plane_rad: pulse_to_fin(servo2) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pulses_are_clamped_and_neutral_when_undefined() {
        assert_eq!(clamp_pulse(1500.4), 1500);
        assert_eq!(clamp_pulse(2600.0), 2000);
        assert_eq!(clamp_pulse(-3.0), 1000);
        assert_eq!(clamp_pulse(f64::NAN), 1500);
        assert_eq!(fin_to_pulse(f64::INFINITY), 1500);
    }

    #[test]
    fn documented_scale_points() {
        assert_eq!(FIN_FULL_SCALE_RAD, 30f64.to_radians(), "30° exactly, whichever way it is written");
        assert_eq!((fin_to_pulse(-FIN_FULL_SCALE_RAD), fin_to_pulse(0.0), fin_to_pulse(FIN_FULL_SCALE_RAD)), (1000, 1500, 2000));
        assert_eq!(
            (thrust_to_pulse(0.0), thrust_to_pulse(1000.0), thrust_to_pulse(2000.0), thrust_to_pulse(5000.0)),
            (1000, 1500, 2000, 2000)
        );
        assert_eq!((shaft_to_pulse(0.0), shaft_to_pulse(2500.0), shaft_to_pulse(5000.0)), (1000, 1500, 2000));
        let a = decode_actuators(2000, 1000, 1500).unwrap();
        assert!((a.thrust_n - 1000.0).abs() < 1e-9);
        assert!((a.rudder_rad - 30f64.to_radians()).abs() < 1e-12);
        assert!((a.stern_plane_rad + 30f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn round_trip_within_half_a_microsecond() {
        // encode → decode recovers the value to the pulse quantum (1 µs = 0.06° of fin, 2 N of thrust)
        for i in -40..=40 {
            let rad = f64::from(i) * 0.75f64.to_radians(); // −30°..30°
            let back = pulse_to_fin(fin_to_pulse(rad));
            assert!((back - rad).abs() <= 0.5 / 500.0 * FIN_FULL_SCALE_RAD + 1e-15, "{rad} → {back}");
        }
        for i in 0..=100 {
            let n = f64::from(i) * 20.0;
            let back = pulse_to_thrust(thrust_to_pulse(n));
            assert!((back - n).abs() <= 1.0 + 1e-12, "{n} → {back}");
        }
        // decode → encode is exact for every valid pulse
        for us in PULSE_MIN_US..=PULSE_MAX_US {
            let a = decode_actuators(us, us, us).unwrap();
            assert_eq!((fin_to_pulse(a.rudder_rad), fin_to_pulse(a.stern_plane_rad), thrust_to_pulse(a.thrust_n)), (us, us, us));
        }
    }

    #[test]
    fn out_of_range_pulses_name_the_field() {
        let e = decode_actuators(1500, 0, 1500).unwrap_err();
        assert_eq!(e, ServoError { field: "servo2_raw", value: 0 });
        assert!(e.to_string().contains("servo2_raw = 0"), "{e}");
        assert_eq!(decode_actuators(2001, 1500, 1500).unwrap_err().field, "servo1_raw");
        assert_eq!(decode_actuators(1500, 1500, 999).unwrap_err().field, "servo3_raw");
    }
}
