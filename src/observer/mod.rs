//! Eq. (3)–(12): the T-S fuzzy observer.
//!
//! | module | paper | concern |
//! |---|---|---|
//! | [`rules`] | eq. (3)–(8) | premises, memberships, 256 rules, weights, the affine collapse |
//! | [`ts_observer`] | eq. (9)–(11) | the adaptive T-S observer at run time, the [`StateObserver`] trait |
//! | [`baseline`] | — | single-model Luenberger observer at the nominal point (comparison) |
//! | [`sensing`] | eq. (4) | the output matrix C chosen by what is measured (DVL locked or not) |
//! | [`current`] | eq. (9) | the current and speed through the water from the unknown-input estimate |
//! | [`gains`] | eq. (11)–(12) | P, L_i, their file and independent verification |
//! | `design` | eq. (12) | the offline LMI design (feature `design`) |

pub mod baseline;
pub mod current;
pub mod rules;
pub mod sensing;
pub mod ts_observer;

#[cfg(feature = "design")]
pub mod design;
pub mod gains;

pub use baseline::LuenbergerObserver;
pub use rules::{PremiseRanges, TsModel};
pub use sensing::Sensing;
pub use ts_observer::{Estimate, ObserverError, ObserverParams, ObserverStats, RuleGains, StateObserver, TsObserver, WaterCurrent};
