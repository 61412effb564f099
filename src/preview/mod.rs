//! `--strategy switching-preview`: what the companion can know ahead, fed to the paper's strategies.
//!
//! The paper's f1 (eq. 14) acts on the yaw rate r̂ and f2 (eq. 18) on the heave and pitch of a
//! level-off: both react once a turn or a level-off **has begun**. With the rudder saturated this
//! vehicle turns on a ~13 m radius at every speed and coasts from 2.5 to 1.8 m/s in ~34 m with zero
//! thrust (docs/speed.md), so a law that slows only once the turn has begun turns at nearly full
//! speed. This module gives the same strategies and the same switching law what lies ahead:
//!
//! | file | what |
//! |---|---|
//! | [`download`] | the mission download (MISSION_REQUEST_LIST … MISSION_ACK), timeouts on vehicle time |
//! | [`route`] | the downloaded waypoints in local NED, the turn at each waypoint |
//! | this file | [`Preview`]: mission, MISSION_CURRENT, HOME_POSITION, NAV_CONTROLLER_OUTPUT and LOCAL_POSITION_NED → [`Ahead`] |
//!
//! ## What is ahead, and how it enters the strategies ([`crate::speed::Ahead`])
//! - **Coast distance** s_c(û) = L·ln(û/u_min) + margin: with zero thrust m_eff·u̇ = −c_d·u², so
//!   u falls as u₀·e^(−s/L) with L = m_eff/c_d (`SPD_PV_COAST`, 102 m = 5 650 kg / 55.4 kg/m for this
//!   vehicle): the distance to coast down to u_min. `SPD_PV_MARGIN` covers the speed loop's lag.
//! - **A turn ahead**: the waypoint being flown to has a course change of at least `SPD_PV_TURN`
//!   to the next leg, and the vehicle is within s_c(û) of where the turn begins (the waypoint's
//!   acceptance radius, `SPD_PV_WP_RAD` or its param2). The turn will demand r = û/R
//!   (`SPD_PV_R_TURN`, the full-rudder radius): that yaw rate replaces r̂ in χ and in f1 while it
//!   exceeds |r̂|, so the law selects the lever plane and f1 decelerates **before** the turn.
//! - **A turn in progress**: after the leg switch, while the heading is more than `SPD_PV_HDG` off
//!   the autopilot's nav bearing (NAV_CONTROLLER_OUTPUT.nav_bearing; without it, the bearing to the
//!   waypoint), the same demand holds, bridging the second before the yaw rate builds up. Once the
//!   vehicle points down the new leg and |r̂| < k, f1 accelerates back to u_max (eq. 13–14 as is).
//! - **A level-off ahead**: the vehicle is climbing or diving (|ż| > 0.1 m/s) toward the target
//!   depth and the remaining depth is within s_c(û)·|ż|/|v| (the depth covered while coasting) plus
//!   `SPD_PV_LVL` (the depth error at which the autopilot's depth loop leaves its pitch bound). The
//!   level-off will produce body heave of the sign that (18) reads as "levelling off" (ŵ > 0 out of
//!   a dive, < 0 out of a climb); [`LEVEL_OFF_HEAVE_MPS`] of that sign replaces ŵ in χ and in f2,
//!   so the vertical strategy decelerates before the level-off instead of during it. Once begun, the
//!   level-off demand holds until the vehicle is within 1 m of the target depth.
//! - **The envelope** (after σ, whatever the strategy; docs/speed.md §5): a cap, the coast-down
//!   curve to the turn's speed sqrt(`SPD_PV_ALAT`·R) before a turn and that speed in it; and a
//!   floor near and in a turn, |c⊥|/sin(`SPD_PV_CRAB`) with c⊥ the larger current across the turn's
//!   legs: a slow vehicle crabs by asin(c⊥/u) into a cross current, and a 90° corner off that leg
//!   becomes 90° + β of heading (our extension: the paper flies in still water). The floor wins.
//!
//! Distances come from NAV_CONTROLLER_OUTPUT (wp_dist, alt_error) when one arrived within
//! [`NCO_FRESH_MS`] of vehicle time and says the autopilot navigates (wp_dist > 0), else from the
//! downloaded route and LOCAL_POSITION_NED. The course change needs the mission in both cases.
//!
//! ## When there is nothing to preview
//! No mission yet, a download that failed (timeout, NAK, count 0, a non-finite item), no
//! HOME_POSITION, no fresh position, a route the preview cannot use, or a mission changed on the
//! vehicle (MISSION_CURRENT's mission_id or total differs from the downloaded one; a total of 0 is
//! the spec's "not supported", no count, and UINT16_MAX its "no mission present"): [`Ahead`] is
//! empty and the controller is exactly `switching`. Each change of that state is said once
//! ([`Preview::take_notices`]: the log and a STATUSTEXT), and the download is retried after
//! `SPD_PV_RETRY` of vehicle time, or at once when MISSION_CURRENT shows a changed mission. A
//! NAV_CONTROLLER_OUTPUT with a non-finite field is rejected and counted, said once, and the
//! route's own geometry is used until a valid one arrives.

pub mod download;
pub mod route;

use mavlink::MessageData;
use mavlink::dialects::common::*;

use crate::params::{self, P};
use crate::speed::Ahead;
use download::{Download, Mission, Outcome};
use route::{Route, wrap_pi};

/// Heave presented to f2 for a level-off ahead, m/s: the body heave of this vehicle's level-off
/// from its 25° pitch bound (0.05–0.2 m/s, see `SPD_EPS2`), well outside the ε2 dead band.
pub const LEVEL_OFF_HEAVE_MPS: f64 = 0.1;
/// A NAV_CONTROLLER_OUTPUT (2 Hz) is used for this long of vehicle time.
pub const NCO_FRESH_MS: u32 = 1500;
/// A LOCAL_POSITION_NED older than this (vehicle time) is not previewed from.
const POS_FRESH_MS: u32 = 1000;
/// Vertical speed below which the vehicle is not climbing or diving, m/s.
const VERTICAL_MPS: f64 = 0.1;
/// A level-off is over within this depth of its target, m (auv-sitl's depth-loop integration zone).
const LEVEL_DONE_M: f64 = 1.0;

/// The preview's parameters (table rows `SPD_PV_*`, `SPD_U_MIN`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreviewParams {
    pub coast_m: f64,
    pub margin_m: f64,
    pub wp_radius_m: f64,
    pub turn_radius_m: f64,
    pub turn_min_rad: f64,
    pub heading_rad: f64,
    pub level_m: f64,
    pub timeout_s: f64,
    pub retry_s: f64,
    pub u_min_mps: f64,
    /// Lateral acceleration allowed in a turn, m/s² (0: no speed cap).
    pub turn_accel_mps2: f64,
    /// Largest crab angle a turn's speed may leave in the current across its legs, rad (0: off).
    pub crab_max_rad: f64,
}

impl PreviewParams {
    pub fn from_set(set: &auv_mavlink::ParamSet) -> Self {
        let g = |p| params::get_decimal(set, p);
        Self {
            coast_m: g(P::SPD_PV_COAST),
            margin_m: g(P::SPD_PV_MARGIN),
            wp_radius_m: g(P::SPD_PV_WP_RAD),
            turn_radius_m: g(P::SPD_PV_R_TURN),
            turn_min_rad: g(P::SPD_PV_TURN).to_radians(),
            heading_rad: g(P::SPD_PV_HDG).to_radians(),
            level_m: g(P::SPD_PV_LVL),
            timeout_s: g(P::SPD_PV_TMO),
            retry_s: g(P::SPD_PV_RETRY),
            u_min_mps: g(P::SPD_U_MIN),
            turn_accel_mps2: g(P::SPD_PV_ALAT),
            crab_max_rad: g(P::SPD_PV_CRAB).to_radians(),
        }
    }

    /// The speed a turn of course change `angle_rad` may be flown at through the water: the
    /// lateral acceleration u²/R held to `SPD_PV_ALAT`, with R the radius of the arc that joins
    /// the two legs inside the acceptance circle (PX4's `computeMaxSpeedInWaypoint`:
    /// R = ρ·tan(α/2), α the angle between the legs, π for none), and never below the full-rudder
    /// radius. A 90° turn with ρ = 15 m gives R = 15 m and, at 0.22 m/s², 1.82 m/s; a 30° turn
    /// R = 56 m and 3.5 m/s (no cap at u_max = 2.5). Never below u_min (eq. 20). None without a cap.
    pub fn turn_speed_mps(&self, angle_rad: f64, radius_m: f64) -> Option<f64> {
        if self.turn_accel_mps2 <= 0.0 || !angle_rad.is_finite() {
            return None;
        }
        let between = std::f64::consts::PI - angle_rad.abs().min(std::f64::consts::PI);
        let r = (radius_m * (0.5 * between).tan()).max(self.turn_radius_m);
        Some((self.turn_accel_mps2 * r).sqrt().max(self.u_min_mps))
    }

    /// With `SPD_PV_CRAB`, the speed through the water at which a current `cross_mps` across a
    /// turn's legs is held with a crab angle of at most β_max: u ≥ |c⊥| / sin β_max. A slow vehicle
    /// in a cross current crabs into it by asin(c⊥/u), and a 90° turn off that leg is 90° + β of
    /// heading: the turn lasts longer and carries further past the new leg's line. None when off
    /// or without a usable current.
    pub fn crab_floor_mps(&self, cross_mps: f64) -> Option<f64> {
        (self.crab_max_rad > 0.0 && cross_mps.is_finite() && cross_mps != 0.0).then(|| cross_mps.abs() / self.crab_max_rad.sin())
    }

    /// The highest speed (through the water) from which coasting with zero thrust reaches `u_end`
    /// within `dist_m` over ground, with `along_mps` of current along the course: the water-frame
    /// coast u̇ = −u²/L takes L·(1/u_end − 1/u₀) of time, over which the current adds its drift, so
    /// s(u₀) = L·ln(u₀/u_end) + c·L·(1/u_end − 1/u₀); solved for u₀ by bisection (s grows with u₀
    /// while u_end + c > 0). `SPD_PV_MARGIN` of the distance covers the speed loop's lag.
    pub fn coast_from_mps(&self, u_end: f64, dist_m: f64, along_mps: f64) -> f64 {
        let d = (dist_m - self.margin_m).max(0.0);
        let l = self.coast_m;
        let s = |u0: f64| l * (u0 / u_end).ln() + along_mps * l * (1.0 / u_end - 1.0 / u0);
        if d == 0.0 || s(u_end * 4.0) <= d {
            return if d == 0.0 { u_end } else { f64::INFINITY };
        }
        let (mut lo, mut hi) = (u_end, u_end * 4.0);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if s(mid) > d { hi = mid } else { lo = mid }
        }
        lo
    }

    /// s_c(û): distance to coast from û down to u_min with zero thrust, plus the margin, m.
    pub fn coast_distance_m(&self, u_mps: f64) -> f64 {
        let s = if u_mps > self.u_min_mps { self.coast_m * (u_mps / self.u_min_mps).ln() } else { 0.0 };
        s + self.margin_m
    }
}

/// The vehicle's state the preview reads on each control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nav {
    /// Surge through the water when the current is known (what the speed law sees), m/s.
    pub u_mps: f64,
    pub yaw_rad: f64,
    /// The current estimate, towards north and east, m/s (None: not known yet, taken as 0).
    pub current_ne_mps: Option<[f64; 2]>,
}

/// Counters of the preview (never reset).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PreviewStats {
    pub downloads: u64,
    pub download_failures: u64,
    pub nco_rejected: u64,
    pub ticks_turn: u64,
    pub ticks_level_off: u64,
}

#[derive(Debug, Clone, Copy)]
struct Nco {
    recv_ms: u32,
    wp_dist_m: f64,
    nav_bearing_rad: f64,
    alt_error_m: f64,
}

#[derive(Debug, Clone, PartialEq)]
enum Status {
    Waiting,
    On,
    Off(String),
}

/// Mission, position and navigation state → [`Ahead`] (module docs).
#[derive(Debug, Clone)]
pub struct Preview {
    p: PreviewParams,
    download: Download,
    mission: Option<Mission>,
    route: Option<Route>,
    home_deg: Option<(f64, f64)>,
    current_seq: Option<u16>,
    /// MISSION_CURRENT.mission_state says the mission is not being flown (not started, paused,
    /// complete): nothing is ahead. An autopilot that leaves the field 0 (unknown) is previewed.
    mission_idle: bool,
    nco: Option<Nco>,
    nco_bad: bool,
    pos: Option<(u32, [f64; 3], [f64; 3])>,
    retry_at_ms: Option<u32>,
    home_requested_ms: Option<u32>,
    status: Status,
    notices: Vec<(bool, String)>,
    stats: PreviewStats,
    last_ahead: Ahead,
    /// A level-off in progress: (target depth, sign of ż when it began).
    level_off: Option<(f64, f64)>,
}

impl Preview {
    /// A preview of the autopilot `target` (sysid, compid).
    pub fn new(p: PreviewParams, target: (u8, u8)) -> Self {
        Self {
            download: Download::new(target, p.timeout_s),
            p,
            mission: None,
            route: None,
            home_deg: None,
            current_seq: None,
            mission_idle: false,
            nco: None,
            nco_bad: false,
            pos: None,
            retry_at_ms: None,
            home_requested_ms: None,
            status: Status::Waiting,
            notices: Vec::new(),
            stats: PreviewStats::default(),
            last_ahead: Ahead::default(),
            level_off: None,
        }
    }

    pub fn set_params(&mut self, p: PreviewParams) {
        self.download.set_timeout(p.timeout_s);
        self.p = p;
    }

    pub fn set_target(&mut self, target: (u8, u8)) {
        self.download.set_target(target);
    }

    pub fn stats(&self) -> PreviewStats {
        self.stats
    }

    /// Whether [`Ahead`] is being computed (mission, home and route in hand).
    pub fn active(&self) -> bool {
        self.status == Status::On
    }

    /// (warning?, text) of each change of state since the last call: for the log and STATUSTEXT.
    pub fn take_notices(&mut self) -> Vec<(bool, String)> {
        std::mem::take(&mut self.notices)
    }

    fn set_status(&mut self, s: Status) {
        if self.status == s {
            return;
        }
        match &s {
            Status::On => {
                let n = self.route.as_ref().map_or(0, |r| r.points.len());
                self.notices.push((false, format!("preview on: {n} waypoints")));
            }
            Status::Off(why) => self.notices.push((true, format!("preview off: {why}"))),
            Status::Waiting => {}
        }
        self.status = s;
    }

    fn forget_mission(&mut self, why: String) {
        self.mission = None;
        self.route = None;
        self.set_status(Status::Off(why));
    }

    fn rebuild_route(&mut self) {
        let (Some(m), Some(home)) = (&self.mission, self.home_deg) else { return };
        match Route::new(m, home) {
            Ok(r) => {
                self.route = Some(r);
                self.set_status(Status::On);
            }
            Err(why) => {
                self.route = None;
                self.set_status(Status::Off(why));
            }
        }
    }

    /// A message from the vehicle's autopilot; `now_ms` is the latest vehicle time.
    pub fn on_message(&mut self, msg: &MavMessage, now_ms: u32, out: &mut Vec<MavMessage>) {
        match msg {
            MavMessage::MISSION_COUNT(_) | MavMessage::MISSION_ITEM_INT(_) | MavMessage::MISSION_ACK(_) => {
                match self.download.on_message(msg, now_ms, out) {
                    Some(Outcome::Loaded(m)) => {
                        self.stats.downloads += 1;
                        tracing::info!("mission of {} items downloaded (opaque id {})", m.items.len(), m.opaque_id);
                        self.mission = Some(m);
                        self.retry_at_ms = None;
                        if self.home_deg.is_some() {
                            self.rebuild_route();
                        }
                    }
                    Some(Outcome::Failed(why)) => self.download_failed(why, now_ms),
                    None => {}
                }
            }
            MavMessage::MISSION_CURRENT(c) => {
                self.current_seq = Some(c.seq);
                self.mission_idle = matches!(
                    c.mission_state,
                    MissionState::MISSION_STATE_NO_MISSION
                        | MissionState::MISSION_STATE_NOT_STARTED
                        | MissionState::MISSION_STATE_PAUSED
                        | MissionState::MISSION_STATE_COMPLETE
                );
                let Some(m) = &self.mission else { return };
                let n = m.items.len();
                // total: 0 "not supported" (no count to compare), UINT16_MAX "no mission present"
                let changed = if c.total == u16::MAX {
                    Some("vehicle has no mission".to_string())
                } else if c.total != 0 && usize::from(c.total) + 1 != n {
                    Some(format!("mission changed ({} items)", usize::from(c.total) + 1))
                } else if c.mission_id != 0 && m.opaque_id != 0 && c.mission_id != m.opaque_id {
                    Some("mission changed (new id)".to_string())
                } else {
                    None
                };
                if let Some(why) = changed {
                    self.forget_mission(why);
                    if c.total != u16::MAX && !self.download.busy() {
                        self.download.start(now_ms, out);
                    } else {
                        self.retry_at_ms = Some(now_ms.saturating_add((self.p.retry_s * 1e3) as u32));
                    }
                }
            }
            MavMessage::HOME_POSITION(h) => {
                let home = (f64::from(h.latitude) * 1e-7, f64::from(h.longitude) * 1e-7);
                if self.home_deg != Some(home) {
                    self.home_deg = Some(home);
                    self.rebuild_route();
                }
            }
            MavMessage::NAV_CONTROLLER_OUTPUT(n) => {
                let floats = [
                    ("nav_roll", n.nav_roll),
                    ("nav_pitch", n.nav_pitch),
                    ("alt_error", n.alt_error),
                    ("aspd_error", n.aspd_error),
                    ("xtrack_error", n.xtrack_error),
                ];
                if let Some((name, v)) = floats.iter().find(|(_, v)| !v.is_finite()) {
                    self.stats.nco_rejected += 1;
                    self.nco = None;
                    if !self.nco_bad {
                        self.nco_bad = true;
                        self.notices.push((true, format!("NAV_CONTROLLER_OUTPUT.{name} = {v}")));
                    }
                    return;
                }
                if self.nco_bad {
                    self.nco_bad = false;
                    self.notices.push((false, "NAV_CONTROLLER_OUTPUT valid".to_string()));
                }
                self.nco = Some(Nco {
                    recv_ms: now_ms,
                    wp_dist_m: f64::from(n.wp_dist),
                    nav_bearing_rad: f64::from(n.nav_bearing).to_radians(),
                    alt_error_m: f64::from(n.alt_error),
                });
            }
            MavMessage::LOCAL_POSITION_NED(l) => {
                let v = [l.x, l.y, l.z, l.vx, l.vy, l.vz];
                if v.iter().all(|x| x.is_finite()) {
                    let f = |x: f32| f64::from(x);
                    self.pos = Some((l.time_boot_ms, [f(l.x), f(l.y), f(l.z)], [f(l.vx), f(l.vy), f(l.vz)]));
                }
            }
            _ => {}
        }
    }

    fn download_failed(&mut self, why: String, now_ms: u32) {
        self.stats.download_failures += 1;
        self.retry_at_ms = Some(now_ms.saturating_add((self.p.retry_s * 1e3) as u32));
        // the same failure every SPD_PV_RETRY (a vehicle without a mission) is told once
        if self.status != Status::Off(why.clone()) {
            tracing::warn!("mission download failed: {why}; retrying every {:.0} s of vehicle time", self.p.retry_s);
        } else {
            tracing::debug!("mission download failed again: {why}");
        }
        self.forget_mission(why);
    }

    /// One control step at vehicle time `now_ms`: protocol timeouts, (re)starts of the download and
    /// the HOME_POSITION request, then what is ahead (empty when the preview is not active).
    pub fn tick(&mut self, now_ms: u32, nav: &Nav, out: &mut Vec<MavMessage>) -> Ahead {
        if let Some(Outcome::Failed(why)) = self.download.tick(now_ms, out) {
            self.download_failed(why, now_ms);
        }
        let due = self.retry_at_ms.is_none_or(|t| now_ms >= t);
        if self.mission.is_none() && !self.download.busy() && due {
            self.retry_at_ms = Some(now_ms.saturating_add((self.p.retry_s * 1e3) as u32));
            self.download.start(now_ms, out);
        }
        let retry_ms = (self.p.retry_s * 1e3) as u32;
        if self.home_deg.is_none() && self.home_requested_ms.is_none_or(|t| now_ms.saturating_sub(t) >= retry_ms) {
            self.home_requested_ms = Some(now_ms);
            out.push(request_home(self.download.target()));
        }
        if self.status != Status::On {
            return Ahead::default();
        }
        let ahead = self.ahead(now_ms, nav);
        if ahead.yaw_rate_radps.is_some() != self.last_ahead.yaw_rate_radps.is_some()
            || ahead.heave_mps.is_some() != self.last_ahead.heave_mps.is_some()
        {
            tracing::debug!(t_s = f64::from(now_ms) * 1e-3, seq = ?self.current_seq, ?ahead, "preview demand changed");
        }
        self.last_ahead = ahead;
        self.stats.ticks_turn += u64::from(ahead.yaw_rate_radps.is_some());
        self.stats.ticks_level_off += u64::from(ahead.heave_mps.is_some());
        ahead
    }

    fn ahead(&mut self, now_ms: u32, nav: &Nav) -> Ahead {
        let (Some(route), Some(seq)) = (&self.route, self.current_seq) else { return Ahead::default() };
        // after the last waypoint the bearing to it points behind the vehicle: no "turn in progress"
        if self.mission_idle {
            self.level_off = None;
            return Ahead::default();
        }
        let Some((t_pos, pos, vel)) = self.pos else { return Ahead::default() };
        if now_ms.abs_diff(t_pos) > POS_FRESH_MS || !nav.u_mps.is_finite() || !nav.yaw_rad.is_finite() {
            return Ahead::default();
        }
        let Some(i) = route.target_index(seq) else { return Ahead::default() };
        let target = route.points[i];
        let nco = self.nco.filter(|n| now_ms.abs_diff(n.recv_ms) <= NCO_FRESH_MS && n.wp_dist_m > 0.0);
        let here = (pos[0], pos[1]);
        let wp_dist_m = nco.map_or_else(|| (target.north_m - pos[0]).hypot(target.east_m - pos[1]), |n| n.wp_dist_m);
        let u = nav.u_mps.max(0.0);
        let coast_m = self.p.coast_distance_m(u);
        let demand = u / self.p.turn_radius_m;
        let mut ahead = Ahead::default();
        let radius_m = target.radius_m.unwrap_or(self.p.wp_radius_m);
        let turn_ahead = route.turn_at(i, here).filter(|t| t.angle_rad.abs() >= self.p.turn_min_rad);
        let bearing = nco.map_or_else(|| (target.east_m - pos[1]).atan2(target.north_m - pos[0]), |n| n.nav_bearing_rad);
        let err = wrap_pi(bearing - nav.yaw_rad);
        if let Some(turn) = turn_ahead
            && wp_dist_m - radius_m <= coast_m
        {
            ahead.yaw_rate_radps = Some(demand.copysign(turn.angle_rad));
        } else if err.abs() > self.p.heading_rad {
            ahead.yaw_rate_radps = Some(demand.copysign(err));
        }
        // The envelope, whatever σ: the speed from which a coast reaches the turn's speed at its
        // start, and the turn's speed while it lasts (the turn just begun at the previous
        // waypoint, or the heading error itself when there is none).
        let mut cap = f64::INFINITY;
        // the floor: the larger current across the two legs of the turn near or in progress
        let mut floor: Option<f64> = None;
        let across =
            |legs: [Option<f64>; 2]| legs.iter().flatten().map(|&course| cross(nav.current_ne_mps, course).abs()).fold(0.0, f64::max);
        if let Some(turn) = turn_ahead
            && let Some(u_turn) = self.p.turn_speed_mps(turn.angle_rad, radius_m)
        {
            let course = route.leg_course_rad(i, here).unwrap_or(nav.yaw_rad);
            let along = nav.current_ne_mps.map_or(0.0, |[n, e]| n * course.cos() + e * course.sin());
            cap = cap.min(self.p.coast_from_mps(u_turn, wp_dist_m - radius_m, along));
            if wp_dist_m - radius_m <= coast_m {
                floor = self.p.crab_floor_mps(across([Some(course), route.leg_course_rad(i + 1, here)]));
            }
        }
        if err.abs() > self.p.heading_rad {
            let angle = match i.checked_sub(1).and_then(|k| route.turn_at(k, here)) {
                Some(t) if t.angle_rad.abs() >= self.p.turn_min_rad => t.angle_rad,
                _ => err,
            };
            let prev_radius = i.checked_sub(1).and_then(|k| route.points[k].radius_m).unwrap_or(self.p.wp_radius_m);
            if let Some(u_turn) = self.p.turn_speed_mps(angle, prev_radius) {
                cap = cap.min(u_turn);
            }
            let legs = [i.checked_sub(1).and_then(|k| route.leg_course_rad(k, here)), route.leg_course_rad(i, here)];
            if let Some(f) = self.p.crab_floor_mps(across(legs)) {
                floor = Some(floor.map_or(f, |g| g.max(f)));
            }
        }
        // the floor wins over the cap: in a current across the legs, track is bought with heel
        if let Some(f) = floor {
            cap = cap.max(f);
        }
        ahead.u_floor_mps = floor;
        ahead.u_cap_mps = cap.is_finite().then_some(cap);
        // depth still to go toward the target (+ down); alt_error = target altitude − altitude
        let to_go_m = nco.map_or(target.depth_m - pos[2], |n| -n.alt_error_m);
        let speed = vel.iter().map(|v| v * v).sum::<f64>().sqrt();
        let vz = vel[2];
        // Latched from its start until within LEVEL_DONE_M of the target (or the target changes):
        // as the level-off slows the vehicle, the coast distance and |ż| shrink and an unlatched
        // test would let go (and f1 accelerate) just before the target depth.
        let latched = self.level_off.filter(|&(depth, sign)| depth == target.depth_m && to_go_m * sign > LEVEL_DONE_M);
        let starts = vz.abs() > VERTICAL_MPS && to_go_m * vz > 0.0 && to_go_m.abs() <= coast_m * vz.abs() / speed + self.p.level_m;
        self.level_off = latched.or(starts.then(|| (target.depth_m, vz.signum())));
        if let Some((_, sign)) = self.level_off {
            ahead.heave_mps = Some(LEVEL_OFF_HEAVE_MPS.copysign(sign));
        }
        ahead
    }
}

/// The current's component across a leg of course `course_rad` (to its right, m/s; 0 without one).
fn cross(current_ne_mps: Option<[f64; 2]>, course_rad: f64) -> f64 {
    current_ne_mps.map_or(0.0, |[n, e]| -n * course_rad.sin() + e * course_rad.cos())
}

/// MAV_CMD_REQUEST_MESSAGE(HOME_POSITION) to the autopilot.
fn request_home(target: (u8, u8)) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: HOME_POSITION_DATA::ID as f32,
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        target_system: target.0,
        target_component: target.1,
        ..Default::default()
    })
}

#[cfg(test)]
mod tests;
