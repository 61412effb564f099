//! The control path of [`Core`], steps 1–5 of the module docs of [`super`]: accept the ATTITUDE,
//! advance vehicle time, build the measurement, estimate (and, through a DVL dropout with
//! `SPD_AID` 1, send the estimate to the autopilot: [`super::aiding`]), run the speed controller,
//! emit the setpoint and the NAMED_VALUE_FLOATs.
//!
//! **Lockstep under loss.** The step on tick k's ATTITUDE uses tick k−1's LOCAL_POSITION_NED and
//! SERVO_OUTPUT_RAW (the vehicle sends ATTITUDE first). A lost copy of either used to go unnoticed:
//! the tick was answered, and step k+1 ran on older data, so the trajectory depended on the loss.
//! Once the vehicle has shown that it sends whole ticks (ATTITUDE, LOCAL_POSITION_NED and
//! SERVO_OUTPUT_RAW with one timestamp), the setpoint answering tick k is **held** until tick k's
//! LOCAL_POSITION_NED and SERVO_OUTPUT_RAW have arrived too: a lost one leaves the tick unanswered,
//! the vehicle sends the whole tick again after its retransmission timeout, and the held setpoint
//! goes out when the missing part arrives. Every step then sees exactly what it would have without
//! loss. In lockstep the step also takes the newest samples strictly older than its ATTITUDE, so a
//! tick's own velocity that overtakes its ATTITUDE is not used one step early. A held setpoint that
//! the vehicle stopped waiting for (the next tick's ATTITUDE arrives) is dropped and counted; after
//! [`HOLD_GIVE_UP`] of them in a row holding stops (a vehicle that does not send whole ticks).

use std::time::Instant;

use mavlink::dialects::common::*;
use mavlink::types::CharArray;
use nalgebra::{Vector3, Vector5};

use super::*;
use crate::observer::Sensing;

/// A change of `time_boot_ms` by more than this between two ATTITUDEs is a jump, ms.
pub const TIME_JUMP_MS: u32 = 1000;
/// Samples that must continue a jumped timeline before it is believed.
pub const TIME_JUMP_CONFIRM: u32 = 3;
/// Time constant of the current fit's forgetting [s]: long against a lawnmower leg (~5 min here),
/// short against a tide.
pub const CURRENT_WINDOW_S: f64 = 600.0;
/// Held setpoints in a row that the vehicle moved on from before holding is given up.
pub const HOLD_GIVE_UP: u32 = 3;
/// Rate of vehicle time at which the current fit takes a sample and the estimate is refreshed, Hz:
/// its own rate, so that the estimate the speed law reads does not depend on `SPD_NVF_HZ` (5 Hz is
/// that parameter's default, so the default telemetry sees the same estimate).
pub const CURRENT_HZ: f64 = 5.0;

/// A measurement and the outputs it has (C).
type Sensed = (Vector5<f64>, Sensing);

/// Lockstep: the parts of the current tick that have arrived and the setpoint waiting for them.
#[derive(Debug, Default)]
pub(super) struct TickHold {
    /// `time_boot_ms` of the last LOCAL_POSITION_NED from the vehicle (accepted or not).
    pub(super) lpn_ms: Option<u32>,
    /// `time_usec` of the last SERVO_OUTPUT_RAW from the vehicle (accepted or not).
    pub(super) servo_us: Option<u32>,
    /// The vehicle sends whole ticks: setpoints wait for theirs.
    armed: bool,
    held: Option<MavMessage>,
    abandoned_in_row: u32,
}

impl TickHold {
    /// Whether tick `t_ms` has all three parts (SERVO_OUTPUT_RAW's `time_usec` is the tick's time
    /// in µs as a wrapping u32).
    fn whole(&self, t_ms: u32) -> bool {
        let tick_us = (u64::from(t_ms) * 1000) as u32;
        self.lpn_ms == Some(t_ms) && self.servo_us.is_some_and(|us| us.wrapping_sub(tick_us) < 1000)
    }
}

/// Whether a SERVO_OUTPUT_RAW of `us` (wrapping µs) is older than an ATTITUDE of `t_ms`.
fn servo_before(us: u32, t_ms: u32) -> bool {
    ((u64::from(t_ms) * 1000) as u32).wrapping_sub(us) as i32 > 0
}

impl Core {
    /// One control step per vehicle ATTITUDE (module docs, steps 1–5).
    pub(super) fn on_attitude(&mut self, a: &ATTITUDE_DATA, now: Instant, out: &mut Vec<MavMessage>) {
        let Some(t) = self.accept_attitude(a, out) else { return };
        if self.tick.held.take().is_some() {
            // the vehicle advanced without our answer to the previous tick (its bound passed)
            self.stats.setpoints_abandoned += 1;
            self.tick.abandoned_in_row += 1;
            if self.tick.abandoned_in_row >= HOLD_GIVE_UP {
                self.tick.armed = false;
                tracing::warn!("lockstep: {HOLD_GIVE_UP} held setpoints in a row went unanswered: no longer waiting for whole ticks");
            }
        }
        self.vehicle_heard(now, out);
        let (dt, first) = self.advance_time(t);
        let (y, tau) = self.measurement(a, t);
        let sensing = y.map(|(_, s)| s);
        self.water_current(a);
        self.current_compensation(sensing, a, tau);
        let x = self.estimate(y, tau, dt, first);
        // On a water-track step the velocity is through the water plus the held current: for the
        // autopilot (aiding) and the current fit it is a dropout (no ground reference).
        let bottom = if self.step_water { Some(Sensing::Gyros) } else { sensing };
        // through a dropout, the estimate to the autopilot (before the setpoint: in lockstep the
        // vehicle handles it before it advances)
        if let Some(m) = self.aiding.step(self.aid_enabled(), t, bottom, &x) {
            out.push(m);
        }
        self.stats.aid = self.aiding.stats;
        self.refresh_current(t, &x, bottom, a);
        let x = self.rates_for_law(x, a);
        let (input, to_loop) = self.speed_input(&x, a);
        let ahead = match self.preview.as_mut() {
            Some(p) => {
                let nav = crate::preview::Nav {
                    u_mps: input.u_mps - to_loop,
                    yaw_rad: f64::from(a.yaw),
                    current_ne_mps: self.current.map(|c| [c.ned_mps[0], c.ned_mps[1]]),
                };
                let mut ahead = p.tick(t, &nav, out);
                ahead.u_cap_mps = ahead.u_cap_mps.map(|cap| cap + to_loop);
                self.preview_notices(out);
                ahead
            }
            None => crate::speed::Ahead::default(),
        };
        let mut snap = self.control(&x, &input, &ahead, dt, t);
        snap.sensing = sensing;
        self.emit(&mut snap, out);
        self.last = Some(snap);
    }

    /// Step 1: a finite ATTITUDE whose `time_boot_ms` moved forward, or None. Time going back by
    /// up to [`TIME_JUMP_MS`] is rejected (reordering); a jump of more than that either way is
    /// rejected until [`TIME_JUMP_CONFIRM`] samples in a row continue the new timeline (a vehicle
    /// restart, or a real gap), then the time base and the observer are reset; a repeated time is
    /// counted, and in lockstep answered with the last setpoint again.
    fn accept_attitude(&mut self, a: &ATTITUDE_DATA, out: &mut Vec<MavMessage>) -> Option<u32> {
        let fields = [
            ("roll", a.roll),
            ("pitch", a.pitch),
            ("yaw", a.yaw),
            ("rollspeed", a.rollspeed),
            ("pitchspeed", a.pitchspeed),
            ("yawspeed", a.yawspeed),
        ];
        if let Some((name, v)) = fields.iter().find(|(_, v)| !v.is_finite()) {
            self.reject(&format!("ATTITUDE.{name} = {v}"));
            return None;
        }
        let t = a.time_boot_ms;
        if let Some(prev) = self.last_ctrl_ms {
            if t == prev {
                self.stats.duplicate_samples += 1;
                // (a held setpoint goes out when the rest of its tick arrives)
                if self.tick.held.is_some() {
                    self.stats.setpoints_held += 1;
                } else if self.cfg.lockstep
                    && self.state == LinkState::Commanding
                    && let Some(s) = self.last
                {
                    out.push(self.setpoint(t, &s.out));
                    self.stats.setpoints_sent += 1;
                }
                return None;
            }
            let jump = t < prev.saturating_sub(TIME_JUMP_MS) || t > prev.saturating_add(TIME_JUMP_MS);
            if t < prev && !jump {
                self.reject(&format!("ATTITUDE.time_boot_ms = {t} went back from {prev}"));
                return None;
            }
            if jump && self.state == LinkState::Commanding {
                // One sample far off the timeline is an outlier (or a spoof: one ATTITUDE with
                // time_boot_ms = 4e9 used to reset the observer); a vehicle restart or a real gap
                // shows as samples that continue each other on the new timeline.
                // In lockstep the vehicle repeats a tick only while it waits for our answer to it:
                // a repeated jumped tick confirms the timeline as a new one does (after a
                // companion restart the vehicle, on its own while we were gone, is more than 1 s
                // ahead and resends that one tick until answered; counting only new ticks held it
                // until the companion went stale).
                let n = match self.time_jump {
                    Some((last, n)) if t > last && t - last <= TIME_JUMP_MS => n + 1,
                    Some((last, n)) if self.cfg.lockstep && t == last => n + 1,
                    _ => 1,
                };
                self.time_jump = Some((t, n));
                if n < TIME_JUMP_CONFIRM {
                    self.reject(&format!("ATTITUDE.time_boot_ms = {t} jumps from {prev}: held until {TIME_JUMP_CONFIRM} samples agree"));
                    return None;
                }
                tracing::warn!("vehicle time jumped ({prev} ms → {t} ms, {n} samples agree): observer and time base reset");
                self.restart_time_base();
            } else if jump {
                // not commanding (waiting or stale): the resume resets the time base anyway
                self.restart_time_base();
            }
        }
        self.time_jump = None;
        self.note_rate(ATTITUDE_DATA::ID, t);
        Some(t)
    }

    /// The vehicle is talking (wall time, for staleness): start or resume commanding.
    fn vehicle_heard(&mut self, now: Instant, out: &mut Vec<MavMessage>) {
        let gap_s = self.last_vehicle_wall.map_or(0.0, |t| now.duration_since(t).as_secs_f64());
        self.last_vehicle_wall = Some(now);
        match self.state {
            LinkState::Waiting => {
                tracing::info!(
                    "telemetry from vehicle {}: commanding ({:?} output, {} observer)",
                    self.sysid,
                    self.cfg.output,
                    self.observer.name()
                );
                self.state = LinkState::Commanding;
            }
            LinkState::Stale => {
                self.state = LinkState::Commanding;
                self.stats.resumes += 1;
                tracing::info!("vehicle telemetry resumed after {gap_s:.1} s without it: commanding again");
                // The "no telemetry" text was sent when the link was down (over TCP it can reach the
                // ground station long after, or never): this one says how long the gap was.
                let text = format!("auvspeed: telemetry resumed after {gap_s:.1} s gap");
                out.push(self.statustext(MavSeverity::MAV_SEVERITY_NOTICE, &text));
                self.restart_time_base();
            }
            LinkState::Commanding => {}
        }
    }

    /// Step 3's dt = Δ`time_boot_ms` (vehicle time; 1/`SPD_CTRL_HZ` on the first step after a
    /// (re)start, which is also returned).
    fn advance_time(&mut self, t: u32) -> (f64, bool) {
        let first = self.last_ctrl_ms.is_none();
        let dt = match self.last_ctrl_ms {
            Some(prev) => f64::from(t - prev) * 1e-3,
            None => 1.0 / self.p(P::SPD_CTRL_HZ),
        };
        self.last_att_period_ms = self.last_ctrl_ms.map(|prev| t - prev);
        self.last_ctrl_ms = Some(t);
        self.stats.control_steps += 1;
        (dt, first)
    }

    /// Step 2: y = [u, v, w, q, r] and the outputs it has, and τ from the latest SERVO_OUTPUT_RAW
    /// (at most `SPD_MEAS_TMO_S` old on vehicle time).
    /// * `SPD_VEL_SRC` 0: the latest LOCAL_POSITION_NED velocity rotated with this attitude, if at
    ///   most `SPD_MEAS_TMO_S` old; C = I.
    /// * `SPD_VEL_SRC` 1: the gyros of this ATTITUDE, with the DVL's body velocity when it is locked
    ///   and its sample at most `SPD_DVL_TMO_S` old (C = I); else, with `SPD_DVL_WT` 1, its
    ///   water-track velocity plus the current estimate rotated into this attitude (C = I: the
    ///   same output matrix, so the same LMI gains; the offset is a known input, not a state —
    ///   docs/observer-dvl.md §8); else gyros only (u, v, w NaN).
    fn measurement(&mut self, a: &ATTITUDE_DATA, t: u32) -> (Option<Sensed>, Option<Vector3<f64>>) {
        let (y, tau) = self.measurement_lpn(a, t);
        self.step_water = false;
        if !self.dvl_source() {
            return (y.map(|y| (y, Sensing::Full)), tau);
        }
        let (q, r) = (f64::from(a.pitchspeed), f64::from(a.yawspeed));
        let tmo_ms = self.p(P::SPD_DVL_TMO_S) * 1e3;
        let y = match self.dvl.velocity(t, self.cfg.lockstep, tmo_ms) {
            Some([u, v, w]) => {
                self.dvl.stats.steps_full += 1;
                (Vector5::new(u, v, w, q, r), Sensing::Full)
            }
            None => match self.water_over_ground(a, t, tmo_ms) {
                Some([u, v, w]) => {
                    self.dvl.stats.steps_water += 1;
                    self.step_water = true;
                    (Vector5::new(u, v, w, q, r), Sensing::Full)
                }
                None => {
                    self.dvl.stats.steps_gyros += 1;
                    (Vector5::new(f64::NAN, f64::NAN, f64::NAN, q, r), Sensing::Gyros)
                }
            },
        };
        self.stats.dvl = self.dvl.stats;
        (Some(y), tau)
    }

    /// `SPD_DVL_WT` 1: the water-track velocity (relative to the water) plus the current estimate
    /// in body axes, ν ≈ ν_r + Rᵀ v̂_c: a velocity over ground again, with the current's error in
    /// it. None without a fresh water-track sample or without a current estimate (the water track
    /// alone would read the current as a velocity error).
    fn water_over_ground(&self, a: &ATTITUDE_DATA, t: u32, tmo_ms: f64) -> Option<[f64; 3]> {
        if self.p(P::SPD_DVL_WT) < 0.5 {
            return None;
        }
        let w = self.dvl.water_velocity(t, self.cfg.lockstep, tmo_ms)?;
        let c = self.current?;
        let c = telemetry::ned_to_body(c.ned_mps, f64::from(a.roll), f64::from(a.pitch), f64::from(a.yaw));
        Some([w[0] + c[0], w[1] + c[1], w[2] + c[2]])
    }

    fn measurement_lpn(&self, a: &ATTITUDE_DATA, t: u32) -> (Option<Vector5<f64>>, Option<Vector3<f64>>) {
        let meas_tmo_ms = self.p(P::SPD_MEAS_TMO_S) * 1e3;
        // lockstep: the newest samples older than this tick (module docs); else the newest
        let (lpn, tau) = if self.cfg.lockstep {
            (
                [self.lpn, self.lpn_prev].into_iter().flatten().find(|(tl, _)| *tl < t),
                [self.tau, self.tau_prev].into_iter().flatten().find(|(us, _)| servo_before(*us, t)),
            )
        } else {
            (self.lpn, self.tau)
        };
        let y = lpn.filter(|(tl, _)| f64::from(t.abs_diff(*tl)) <= meas_tmo_ms).map(|(_, v)| {
            telemetry::measurement(
                v,
                f64::from(a.roll),
                f64::from(a.pitch),
                f64::from(a.yaw),
                f64::from(a.pitchspeed),
                f64::from(a.yawspeed),
            )
        });
        let tau =
            tau.filter(|(us, _)| f64::from((t.wrapping_mul(1000)).wrapping_sub(*us) as i32).abs() <= meas_tmo_ms * 1e3).map(|(_, tau)| tau);
        (y, tau)
    }

    /// Step 3: the observer updates with a fresh y (τ, or the last commanded thrust with the fins
    /// neutral if no actuator feedback arrived yet), predicts without one; returns x̂.
    fn estimate(&mut self, y: Option<Sensed>, tau: Option<Vector3<f64>>, dt: f64, first: bool) -> Vector5<f64> {
        if first && let Some((y, Sensing::Full)) = y {
            self.observer.reset(&y);
        }
        // no actuator feedback yet: the last thrust we commanded, fins neutral
        let tau = tau.unwrap_or_else(|| Vector3::new(self.last.map_or(0.0, |s| s.out.thrust_n), 0.0, 0.0));
        self.step_tau = tau;
        let result = match y {
            Some((y, sensing)) => {
                self.stats.observer_updates += 1;
                self.observer.update_sensed(&y, sensing, &tau, dt).map(|_| ())
            }
            None => {
                self.stats.observer_predictions += 1;
                self.observer.predict(dt).map(|_| ())
            }
        };
        if let Err(e) = result {
            self.stats.observer_errors += 1;
            match e {
                ObserverError::EstimateReset { .. } | ObserverError::PredictionReset { .. } => tracing::warn!("observer: {e}"),
                _ => tracing::debug!("observer: {e}"),
            }
        }
        self.observer.estimate().x_hat
    }

    /// The q, r the speed law reads (`SPD_RATE_SRC`): 1 (default) the gyros of this ATTITUDE in
    /// place of x̂'s rate states. No navigation filter should be worse than its own sensor, and the
    /// observer's q̂, r̂ are: their gains are ~1 s⁻¹ (eq. 12 with α ≤ 0.5), so they carry the
    /// reduced model's rate errors, 2–4× the gyro noise with the velocity measured and ~10× on the
    /// gyros alone (docs/observer-dvl.md §5). The observer itself still runs on its own x̂ (the
    /// paper's eq. 5–11 are untouched); only what eq. (13)–(27) and SPD_Q/SPD_R read changes.
    /// 0: x̂ as the paper has it.
    fn rates_for_law(&self, mut x: Vector5<f64>, a: &ATTITUDE_DATA) -> Vector5<f64> {
        if self.p(P::SPD_RATE_SRC) >= 0.5 {
            x[3] = f64::from(a.pitchspeed);
            x[4] = f64::from(a.yawspeed);
        }
        x
    }

    /// What eq. (13)–(27) see, and what to add to a speed through the water to give the speed the
    /// loop holds (for the preview's cap, which is a water speed: heel follows u_r², not the speed
    /// over ground). x̂ is over ground; ν_c = Rᵀ v̂_c^n is the current estimate in body axes (zero
    /// until the current fit spans the plane). Fossen's relative velocity ν_r = ν̂ − ν_c is what the
    /// loads depend on. `SPD_SW_REL` (switched strategies only; the baselines `pid` and `thrust`
    /// stay over ground, they draw the frontier every law is judged against):
    /// * 0: everything over ground (the reading before the current estimate existed);
    /// * 1: the motion states of the law and the strategies through the water (v̂_r, ŵ_r: pitched
    ///   in a current along the heading, the ground-referenced heave carries c·sin θ and holds the
    ///   vertical plane), the speed loop (û − u_com, eq. 15/19/21, and the PID 16) over ground;
    /// * 2: all of it through the water, the PID included (u_com is a speed through the water).
    ///
    /// docs/paper-map.md §3.12.
    fn speed_input(&self, x: &Vector5<f64>, a: &ATTITUDE_DATA) -> (SpeedInput, f64) {
        let switched = matches!(self.speed.kind(), StrategyKind::Switching | StrategyKind::SwitchingPreview);
        let c = self
            .current
            .map(|c| telemetry::ned_to_body(c.ned_mps, f64::from(a.roll), f64::from(a.pitch), f64::from(a.yaw)))
            .unwrap_or([0.0; 3]);
        let mode = if switched { self.p(P::SPD_SW_REL).round() as i32 } else { 0 };
        let (u, v, w, to_loop) = match mode {
            0 => (x[0], x[1], x[2], c[0]),
            1 => (x[0], x[1] - c[1], x[2] - c[2], c[0]),
            _ => (x[0] - c[0], x[1] - c[1], x[2] - c[2], 0.0),
        };
        (SpeedInput { u_mps: u, v_mps: v, w_mps: w, q_radps: x[3], r_radps: x[4], theta_rad: f64::from(a.pitch) }, to_loop)
    }

    /// Step 4: the speed controller's tick on `input` ([`Self::speed_input`]); kept as the latest
    /// [`ControlSnapshot`].
    fn control(&mut self, x: &Vector5<f64>, input: &SpeedInput, ahead: &crate::speed::Ahead, dt: f64, t: u32) -> ControlSnapshot {
        let o = self.speed.tick_ahead(input, ahead, dt);
        if o.switched {
            self.stats.strategy_switches += 1;
            self.stats.mission_switches += u64::from(!self.mission_complete);
            tracing::info!("strategy switch → σ = {} ({:?}) at t = {:.2} s", o.strategy.sigma(), o.strategy, f64::from(t) * 1e-3);
        }
        ControlSnapshot { time_boot_ms: t, x_hat: [x[0], x[1], x[2], x[3], x[4]], out: o, ahead: *ahead, sensing: None, current: None }
    }

    /// Step 5: the setpoint (while commanding: every ATTITUDE in lockstep, else at `SPD_SP_HZ` on
    /// vehicle time) and the NAMED_VALUE_FLOAT telemetry at `SPD_NVF_HZ`.
    fn emit(&mut self, snap: &mut ControlSnapshot, out: &mut Vec<MavMessage>) {
        let (t, x, o) = (snap.time_boot_ms, snap.x_hat, snap.out);
        let o = &o;
        if self.state == LinkState::Commanding {
            let sp_ms = 1000.0 / self.p(P::SPD_SP_HZ);
            let due = self.cfg.lockstep || self.last_sp_ms.is_none_or(|l| f64::from(t - l) >= sp_ms - 0.5);
            if due {
                self.last_sp_ms = Some(t);
                let sp = self.setpoint(t, o);
                if self.cfg.lockstep && self.tick.armed && !self.tick.whole(t) {
                    self.tick.held = Some(sp);
                } else {
                    self.stats.setpoints_sent += 1;
                    out.push(sp);
                }
            }
        }
        let nvf_hz = self.p(P::SPD_NVF_HZ);
        if nvf_hz > 0.0 && self.last_nvf_ms.is_none_or(|l| f64::from(t - l) >= 1000.0 / nvf_hz - 0.5) {
            self.last_nvf_ms = Some(t);
            self.stats.nvf_sent += 1;
            let named = [
                ("SPD_U", x[0]),
                ("SPD_V", x[1]),
                ("SPD_W", x[2]),
                ("SPD_Q", x[3]),
                ("SPD_R", x[4]),
                ("SPD_SIGMA", f64::from(o.strategy.sigma())),
                ("SPD_UCOM", o.u_com_mps),
                ("SPD_THR", o.thrust_n),
            ];
            let mut push = |name: &str, v: f64| {
                out.push(MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                    time_boot_ms: t,
                    value: v as f32,
                    name: CharArray::from(name),
                }))
            };
            for (name, v) in named {
                push(name, v);
            }
            if let Some(c) = &self.current {
                push("SPD_CUR_N", c.ned_mps[0]);
                push("SPD_CUR_E", c.ned_mps[1]);
                push("SPD_UW", c.u_water_mps);
            }
            if self.dvl_source() {
                push(
                    "SPD_DVL",
                    match snap.sensing {
                        Some(Sensing::Full) if self.step_water => 2.0,
                        Some(Sensing::Full) => 1.0,
                        _ => 0.0,
                    },
                );
            }
        }
        snap.current = self.current;
    }

    /// Whether the observer's model is evaluated in the current estimate (`OBS_NU_R`).
    fn nu_r_model(&self) -> bool {
        match self.p(P::OBS_NU_R).round() as i32 {
            0 => false,
            1 => self.dvl_source(),
            _ => true,
        }
    }

    /// `OBS_NU_R`: the current estimate, held in NED, seen from this attitude, for the observer's
    /// model of this step (ν_c = Rᵀ v̂_c^n, ν̇_c = −ω × ν_c with ω the gyros of this ATTITUDE);
    /// none before the current fit spans the plane.
    fn water_current(&mut self, a: &ATTITUDE_DATA) {
        self.model_current_body = None;
        if !self.nu_r_model() {
            return;
        }
        let c = self.current.map(|c| telemetry::ned_to_body(c.ned_mps, f64::from(a.roll), f64::from(a.pitch), f64::from(a.yaw)));
        self.model_current_body = c;
        self.observer.set_water_current(c.map(|c| {
            let nu_c = Vector3::from(c);
            let omega = Vector3::new(f64::from(a.rollspeed), f64::from(a.pitchspeed), f64::from(a.yawspeed));
            crate::observer::WaterCurrent { nu_c, nu_c_dot: -omega.cross(&nu_c) }
        }));
    }

    /// On a gyros-only step: the change of the current's effect since the DVL was lost, as an
    /// input offset for the observer. The adaptive estimates are held in body axes, but the current
    /// is fixed in the water: after a 90° turn in a 0.5 m/s current the held estimate would push
    /// the vehicle the old way. With ν_c(t) = R(t)ᵀ v̂_c^n (the NED current held from the last
    /// locked step) the offset is f(x̂ − ν_c(t)) − f(x̂ − ν_c(t_loss)) (docs/observer-dvl.md).
    /// Not with `OBS_NU_R`: the model then carries the current at every attitude itself.
    fn current_compensation(&mut self, sensing: Option<Sensing>, a: &ATTITUDE_DATA, tau: Option<Vector3<f64>>) {
        if sensing != Some(Sensing::Gyros) || self.model_current_body.is_some() {
            self.loss_body_current = None;
            return;
        }
        let (Some(model), Some(c)) = (self.current_model.as_ref(), self.current) else { return };
        let at_loss = *self.loss_body_current.get_or_insert(c.body_mps);
        let now = telemetry::ned_to_body(c.ned_mps, f64::from(a.roll), f64::from(a.pitch), f64::from(a.yaw));
        let x = self.observer.estimate().x_hat;
        let tau = tau.unwrap_or(self.step_tau);
        let shifted = |b: [f64; 3]| Vector5::new(x[0] - b[0], x[1] - b[1], x[2] - b[2], x[3], x[4]);
        let d = model.f(&shifted(now), &tau) - model.f(&shifted(at_loss), &tau);
        self.observer.set_gyros_input_offset(&d);
    }

    /// At [`CURRENT_HZ`] of vehicle time: a sample for the current fit and a new estimate.
    fn refresh_current(&mut self, t: u32, x: &Vector5<f64>, sensing: Option<Sensing>, a: &ATTITUDE_DATA) {
        if self.last_current_ms.is_some_and(|l| f64::from(t.wrapping_sub(l)) < 1000.0 / CURRENT_HZ - 0.5) {
            return;
        }
        self.last_current_ms = Some(t);
        self.current = self.current_estimate(t, x, sensing, a);
    }

    /// The current: while the velocity is measured, the sway component of the unknown input's
    /// current ([`crate::observer::current::from_unknown_input`]) feeds the heading-spanning fit
    /// ([`crate::observer::current::CurrentFit`]: the surge component is confounded with the
    /// thrust model's error); while the DVL is not locked the fit is held (a current is fixed in
    /// the water) and seen from this attitude. None until the headings flown span the plane.
    fn current_estimate(
        &mut self,
        t: u32,
        x: &Vector5<f64>,
        sensing: Option<Sensing>,
        a: &ATTITUDE_DATA,
    ) -> Option<crate::observer::current::CurrentEstimate> {
        use crate::observer::current;
        // an estimator without an unknown input has no current to report (not "0 m/s")
        if !self.observer.estimates_unknown_input() {
            return None;
        }
        let model = self.current_model.as_ref()?;
        let att = [f64::from(a.roll), f64::from(a.pitch), f64::from(a.yaw)];
        if let Some(ned) = self.known_current_ned {
            // error budgets: the current as known (Core::set_known_current), not the fit
            return Some(current::CurrentEstimate::from_ned(ned, att, x[0]));
        }
        // With the model in the current (OBS_NU_R) the unknown input carries only what the
        // current estimate ν̂_c of the step misses: solved at ν_r = x̂ − ν̂_c, the sample is ν̂_c plus it.
        let c0 = self.model_current_body.unwrap_or([0.0; 3]);
        let x_r = Vector5::new(x[0] - c0[0], x[1] - c0[1], x[2] - c0[2], x[3], x[4]);
        if sensing == Some(Sensing::Full)
            && let Some(c) = current::from_unknown_input(model, &x_r, &self.step_tau, &self.observer.estimate().disturbance, att)
        {
            self.current_fit.add(f64::from(t) * 1e-3, c0[1] + c.body_mps[1], att);
        }
        let [n, e] = self.current_fit.current_ne()?;
        Some(current::CurrentEstimate::from_ned([n, e, 0.0], att, x[0]))
    }

    /// Lockstep: after a LOCAL_POSITION_NED or SERVO_OUTPUT_RAW, whether the current tick is
    /// whole: the vehicle sends whole ticks (hold from now on), and a held setpoint goes out.
    pub(super) fn release_held(&mut self, out: &mut Vec<MavMessage>) {
        let Some(t) = self.last_ctrl_ms else { return };
        if !self.cfg.lockstep || !self.tick.whole(t) {
            return;
        }
        if !self.tick.armed {
            self.tick.armed = true;
            tracing::debug!("lockstep: the vehicle sends whole ticks; setpoints wait for theirs");
        }
        if let Some(sp) = self.tick.held.take() {
            self.tick.abandoned_in_row = 0;
            self.stats.setpoints_sent += 1;
            out.push(sp);
        }
    }

    pub(super) fn restart_time_base(&mut self) {
        self.last_ctrl_ms = None;
        self.last_att_period_ms = None;
        self.last_sp_ms = None;
        self.last_nvf_ms = None;
        self.last_current_ms = None;
        self.lpn = None;
        self.lpn_prev = None;
        self.tau = None;
        self.tau_prev = None;
        self.tick.held = None;
        self.time_jump = None;
        self.dvl.restart();
        self.aiding.restart();
        self.current_fit = crate::observer::current::CurrentFit::new(CURRENT_WINDOW_S);
    }

    /// The setpoint message for output `o` answering vehicle time `t`.
    pub fn setpoint(&self, t_ms: u32, o: &SpeedOutput) -> MavMessage {
        let full = self.p(P::SPD_THR_FULL);
        let norm = (o.thrust_n / full).clamp(0.0, 1.0) as f32;
        match self.cfg.output {
            OutputMode::Thrust => MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
                time_boot_ms: t_ms,
                q: [1.0, 0.0, 0.0, 0.0],
                body_roll_rate: 0.0,
                body_pitch_rate: 0.0,
                body_yaw_rate: 0.0,
                thrust: norm,
                target_system: self.sysid,
                target_component: AUTOPILOT_COMPID,
                type_mask: THRUST_ONLY,
                thrust_body: [norm, 0.0, 0.0],
            }),
            OutputMode::ManualControl => MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
                x: (f64::from(norm) * 1000.0).round() as i16,
                y: 0,
                z: 500,
                r: 0,
                target: self.sysid,
                ..Default::default()
            }),
            OutputMode::Speed => MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                param1: 1.0,
                param2: o.u_com_mps as f32,
                param3: -1.0,
                param4: 0.0,
                param5: 0.0,
                param6: 0.0,
                param7: 0.0,
                command: MavCmd::MAV_CMD_DO_CHANGE_SPEED,
                target_system: self.sysid,
                target_component: AUTOPILOT_COMPID,
                confirmation: 0,
            }),
        }
    }
}
