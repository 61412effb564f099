//! auvspeed: the T-S fuzzy observer and state-driven speed switching of
//! Z. Wang et al., "Study on Application of T-S Fuzzy Observer in Speed Switching Control of AUVs
//! Driven by States" (Mathematical Problems in Engineering; `docs/paper-map.md` maps it onto the
//! modules), as a MAVLink companion process.
//!
//! | module | paper | concern |
//! |---|---|---|
//! | [`model`] | eq. (1)–(2) | the observer's 5-state model A(x), D(x) from the vehicle file |
//! | [`observer`] | eq. (3)–(12) | premises, memberships, 256 T-S rules, LMI gains, the adaptive observer |
//! | [`speed`] | eq. (13)–(27) | lever-plane, vertical-plane and speed-kept strategies, PID, switching law |
//! | [`runner`] | §5 | one mission run (SITL, ground station, companion over MAVLink) as a library function |
//! | [`rng`] | | the one seeded generator (SplitMix64) for gain-verification blends, sampling, test data |

#[cfg(feature = "sim")]
pub mod campaign;
pub mod companion;
#[cfg(feature = "sim")]
pub mod demo;
pub mod link;
pub mod model;
pub mod observer;
pub mod params;
#[cfg(feature = "sim")]
pub mod report;
pub mod rng;
#[cfg(feature = "sim")]
pub mod runner;
pub mod speed;
