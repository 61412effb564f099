//! Seeded perturbation of the hydrodynamic derivatives, for campaigns that test a companion's
//! robustness to model error: every prime coefficient of the vehicle file's `[hydro.*]` tables
//! (added mass included) is scaled by (1 + e), e uniform in ±`rel`, one draw per coefficient in the
//! file's schema order from a ChaCha8 stream of its own seed. The mass, geometry, cross-flow,
//! propulsion and actuator data stay nominal. Only the plant sees the perturbed file; a companion
//! loads the nominal one, as it would on a real vehicle whose coefficients came from a model.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Uniform};
use vehicle_file::VehicleFile;

/// Scale every hydrodynamic derivative by (1 + e), e ~ U(−rel, rel), drawn from `seed`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HydroPerturbation {
    pub seed: u64,
    /// In (0, 1).
    pub rel: f64,
}

/// Keeps the plant's stream apart from the sensors' (which are seeded with the same seed).
const STREAM: u64 = 0x6879_6472_6f00_0001;

impl HydroPerturbation {
    /// The vehicle file with perturbed derivatives; `None` when `rel` is not in (0, 1).
    pub fn apply(&self, vf: &VehicleFile) -> Option<VehicleFile> {
        if !(self.rel.is_finite() && self.rel > 0.0 && self.rel < 1.0) {
            return None;
        }
        let dist = Uniform::new_inclusive(-self.rel, self.rel).ok()?;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ STREAM);
        let mut out = vf.clone();
        out.hydro = vf.hydro.scaled(&mut |_, _| 1.0 + dist.sample(&mut rng));
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nominal() -> VehicleFile {
        VehicleFile::load(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../params/vehicles/nps_auv.toml"))).unwrap()
    }

    #[test]
    fn every_derivative_moves_within_the_bound_and_the_seed_decides() {
        let vf = nominal();
        let p = HydroPerturbation { seed: 7, rel: 0.1 };
        let a = p.apply(&vf).unwrap();
        assert_eq!(a, p.apply(&vf).unwrap(), "same seed, same plant");
        assert_ne!(a, HydroPerturbation { seed: 8, rel: 0.1 }.apply(&vf).unwrap());
        let (mut moved, mut total) = (0, 0);
        let mut check = |x: f64, y: f64| {
            total += 1;
            if x != 0.0 {
                let r = y / x - 1.0;
                assert!(r.abs() <= 0.1 + 1e-12, "{x} -> {y}");
                moved += usize::from(r != 0.0);
            } else {
                assert_eq!(y, 0.0);
            }
        };
        let (n, q) = (&vf.hydro, &a.hydro);
        check(n.x.udot, q.x.udot);
        check(n.z.wdot, q.z.wdot);
        check(n.m.qdot, q.m.qdot);
        check(n.n.r, q.n.r);
        check(n.y.v, q.y.v);
        check(n.k.p, q.k.p);
        assert!(moved >= 5, "{moved} of {total} moved");
        assert_eq!(a.mass, vf.mass);
        assert_eq!(a.propulsion, vf.propulsion);
        assert!(HydroPerturbation { seed: 1, rel: 1.5 }.apply(&vf).is_none());
        assert!(HydroPerturbation { seed: 1, rel: f64::NAN }.apply(&vf).is_none());
    }
}
