//! The speed authority: the companion's setpoint stream when it is live (with what is told of it,
//! [`super::announce`]), else the autopilot's own cruise-speed loop, feed-forward `CRUISE_FF`·u² plus
//! a PID on the DVL surge speed.

use super::announce::{Announcer, Report};
use super::params::P;
use super::pid::PidGains;
use super::{Autopilot, Event, SEVERITY_NOTICE, SEVERITY_WARNING};

/// The setpoint stream's reports: "live" once it held 2 s; flapping after 3 live spells shorter than
/// that, or 3 dropouts within 30 s; settled once live held 30 s (all simulated time, see [`announce`]).
pub(super) fn new_stream_announcer() -> Announcer {
    Announcer::new(false, 2_000_000, 30_000_000, 3)
}

impl Autopilot {
    pub(super) fn speed_gains(&self, max_thrust: f64) -> PidGains {
        PidGains {
            kp: self.params.value(P::CRUISE_KP),
            ki: self.params.value(P::CRUISE_KI),
            kd: self.params.value(P::CRUISE_KD),
            i_max: self.params.value(P::CRUISE_I_MAX),
            out_min: -max_thrust,
            out_max: max_thrust,
            i_zone: f64::INFINITY,
        }
    }

    /// Feed-forward + PID on surge speed → thrust [N] in 0 … max (the PID's own bounds are shifted by
    /// the feed-forward so its anti-windup sees the real saturation).
    pub(super) fn speed_pid(&mut self, v_cmd: f64, u: f64, accel: f64, dt: f64, max_thrust: f64) -> f64 {
        let ff = (self.params.value(P::CRUISE_FF) * v_cmd * v_cmd).min(max_thrust);
        let g = PidGains { out_min: -ff, out_max: max_thrust - ff, ..self.speed_gains(max_thrust) };
        (ff + self.pid_speed.update(&g, v_cmd - u, -accel, dt)).clamp(0.0, max_thrust)
    }

    /// Raises `SP_TIMEOUT_S` to `floor_s` of simulated time (see `crate::vehicle::stream_timeout_floor_s`).
    pub fn set_stream_timeout_floor_s(&mut self, floor_s: f64) {
        self.stream_timeout_floor_s = if floor_s.is_finite() { floor_s.max(0.0) } else { 0.0 };
    }

    /// The setpoint stream's timeout in force [s of simulated time].
    pub fn stream_timeout_s(&self) -> f64 {
        self.params.value(P::SP_TIMEOUT_S).max(self.stream_timeout_floor_s)
    }

    pub(super) fn update_stream(&mut self, now_us: u64, events: &mut Vec<Event>) {
        let timeout_s = self.stream_timeout_s();
        let timeout_us = (timeout_s * 1e6).round() as u64;
        let live = self.companion.is_some_and(|(_, t)| now_us.saturating_sub(t) <= timeout_us);
        if live != self.stream_live {
            tracing::debug!(time_us = now_us, "companion setpoint stream {}", if live { "live" } else { "stale" });
        }
        // The authority follows the stream at once; only what is told is filtered.
        self.stream_live = live;
        let Some(report) = self.stream_announcer.update(now_us, live) else {
            return;
        };
        let own = format!("own speed control at {:.2} m/s", self.cruise_speed_mps());
        let (severity, text) = match report {
            Report::Good => (SEVERITY_NOTICE, "companion speed setpoints live: companion has speed authority in MISSION".to_string()),
            Report::Bad => (SEVERITY_WARNING, format!("companion speed setpoints stale ({timeout_s:.1} s): {own}")),
            Report::Flapping { changes } => {
                (SEVERITY_WARNING, format!("companion speed setpoints flapping ({changes} changes): {own} whenever stale"))
            }
            Report::Settled { changes } => {
                (SEVERITY_NOTICE, format!("companion speed setpoints live again after {changes} changes: companion has speed authority"))
            }
        };
        if severity == SEVERITY_WARNING {
            tracing::warn!(time_us = now_us, "{text}");
        } else {
            tracing::info!(time_us = now_us, "{text}");
        }
        events.push(Event::Status { severity, text });
    }
}
