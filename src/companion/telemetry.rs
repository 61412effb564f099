//! Decoding the vehicle's telemetry into the observer's measurement y = [u, v, w, q, r] and input
//! τ = [X_prop, δr, δs] (docs/paper-map.md §3.2: C = I, velocities ground-referenced, body frame).
//!
//! - Velocity: LOCAL_POSITION_NED (vx, vy, vz) in NED, rotated into the body frame with the ATTITUDE
//!   Euler angles (ZYX: ψ, θ, φ): v_b = R(φ, θ, ψ)ᵀ v_n.
//! - Rates: ATTITUDE.pitchspeed = q, yawspeed = r (body rates, rad/s).
//! - Actuators: SERVO_OUTPUT_RAW decoded by [`auv_mavlink::servo`], the module the vehicle encodes
//!   with: servo1 rudder `1500 + 500·δr/30°`, servo2 stern plane the same, servo3 thrust
//!   `1000 + 1000·T/2000 N`. Values outside 1000..2000 µs (0 = channel unused) are rejected naming
//!   the field.

use auv_mavlink::servo::{ServoError, decode_actuators};
use nalgebra::{Vector3, Vector5};

/// NED velocity → body frame with roll φ, pitch θ, yaw ψ (rad): v_b = R(φ, θ, ψ)ᵀ v_n
/// ([`crate::observer::current::ned_to_body`], the one rotation the observer and the companion share).
pub fn ned_to_body(v_ned: [f64; 3], roll: f64, pitch: f64, yaw: f64) -> [f64; 3] {
    crate::observer::current::ned_to_body(v_ned, [roll, pitch, yaw])
}

/// y = [u, v, w, q, r].
pub fn measurement(v_ned: [f64; 3], roll: f64, pitch: f64, yaw: f64, q: f64, r: f64) -> Vector5<f64> {
    let [u, v, w] = ned_to_body(v_ned, roll, pitch, yaw);
    Vector5::new(u, v, w, q, r)
}

/// τ = [X_prop N, δr rad, δs rad] from servo1..3 (µs); the error names the field.
pub fn servo_to_tau(servo1: u16, servo2: u16, servo3: u16) -> Result<Vector3<f64>, ServoError> {
    let a = decode_actuators(servo1, servo2, servo3)?;
    Ok(Vector3::new(a.thrust_n, a.rudder_rad, a.stern_plane_rad))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn body_frame_rotation() {
        let c = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b.iter()).all(|(x, y)| (x - y).abs() < 1e-12);
        assert!(c(ned_to_body([2.0, 0.0, 0.0], 0.0, 0.0, 0.0), [2.0, 0.0, 0.0]));
        // heading east, moving east: pure surge
        assert!(c(ned_to_body([0.0, 2.0, 0.0], 0.0, 0.0, std::f64::consts::FRAC_PI_2), [2.0, 0.0, 0.0]));
        // nose down 90°, moving down: pure surge
        assert!(c(ned_to_body([0.0, 0.0, 1.5], 0.0, -std::f64::consts::FRAC_PI_2, 0.0), [1.5, 0.0, 0.0]));
        // rolled 90° to starboard, moving down: body y points down → v
        assert!(c(ned_to_body([0.0, 0.0, 1.0], std::f64::consts::FRAC_PI_2, 0.0, 0.0), [0.0, 1.0, 0.0]));
        // norm preserved
        let b = ned_to_body([1.0, -2.0, 0.5], 0.3, -0.4, 2.0);
        assert!((b.iter().map(|x| x * x).sum::<f64>() - 5.25).abs() < 1e-12);
    }

    #[test]
    fn servo_scaling_as_documented_by_the_vehicle() {
        let t = servo_to_tau(2000, 1000, 1500).unwrap();
        assert!((t[0] - 1000.0).abs() < 1e-9);
        assert!((t[1] - 30f64.to_radians()).abs() < 1e-12);
        assert!((t[2] + 30f64.to_radians()).abs() < 1e-12);
        let e = servo_to_tau(1500, 0, 1500).unwrap_err().to_string();
        assert!(e.contains("servo2_raw = 0"), "{e}");
    }
}
