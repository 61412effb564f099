//! `auv-sitl`: a software-in-the-loop AUV that behaves like a real vehicle in the water and on the wire.
//!
//! The parts, each in its own folder, wired by explicit values rather than shared state:
//!
//! | module | concern |
//! |---|---|
//! | [`plant`] | the water: NPS AUV 6-DOF nonlinear dynamics (Healey & Lienard 1993), actuators, RK4 |
//! | [`sensors`] | what the vehicle can measure: IMU, DVL, pressure depth, dead reckoning (seeded noise) |
//! | [`mission`] | mission items as the MAVLink mission protocol carries them, their validation, geodesy |
//! | [`autopilot`] | mission sequencer, LOS heading and depth guidance, fin PIDs, speed authority, params |
//! | [`sim`] | plant + sensors + autopilot stepped on the simulated clock; truth log |
//! | [`vehicle`] | the MAVLink side: links, router, protocols, telemetry streams, pacing (real time, speed-up, lockstep) |
//! | [`maneuver`] | IMO MSC.137(76) turning circle and zig-zag on the bare plant |
//!
//! `auv-sitl` never depends on `auvspeed`: the plant is written from the equations, independently of
//! the observer's reduced model. Both read the same vehicle file through the `vehicle-file` crate.
//!
//! Simulated time is the only clock: every component takes `now_us`/`dt_s` from [`sim::Sim`], never the
//! wall clock, so real time, `--speedup N` and lockstep give the same trajectory.

pub mod autopilot;
pub mod maneuver;
pub mod mission;
pub mod plant;
pub mod sensors;
pub mod sim;
pub mod vehicle;
