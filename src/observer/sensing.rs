//! What the observer measures at a step: the output matrix C of eq. (4), y = C x.
//!
//! The paper writes C = I: every state of x = [u, v, w, q, r] measured. On a real AUV the gyros give
//! q and r at the control rate, but u, v, w come from a DVL (velocity over ground, a few Hz) that
//! loses bottom lock above its range or over soft ground. So the companion chooses C at every step
//! from what is valid ([`Sensing::Full`] while the DVL is locked, [`Sensing::Gyros`] while it is
//! not), and each C has its own LMI gains (eq. 12 with that C: for `Gyros` a real design problem,
//! since u, v, w are then only seen through the model's coupling to q and r).
//!
//! A C with unmeasured rows is kept as a 5×5 matrix with those rows zero (a selection matrix), so
//! the design, the verification and the runtime keep one shape: y's unmeasured entries are
//! multiplied by zero and never reach the estimate.

use nalgebra::Matrix5;

/// Which outputs are measured at a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Sensing {
    /// DVL locked and gyros: y = [u, v, w, q, r], C = I (the paper's C).
    #[default]
    Full,
    /// Gyros only (DVL not locked): y = [q, r], C = diag(0, 0, 0, 1, 1).
    Gyros,
}

impl Sensing {
    /// The output matrix C (5×5 selection matrix).
    pub fn c(self) -> Matrix5<f64> {
        match self {
            Sensing::Full => Matrix5::identity(),
            Sensing::Gyros => Matrix5::from_diagonal(&nalgebra::Vector5::new(0.0, 0.0, 0.0, 1.0, 1.0)),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Sensing::Full => "full",
            Sensing::Gyros => "gyros",
        }
    }
}
