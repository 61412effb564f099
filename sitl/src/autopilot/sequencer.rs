//! The mission sequencer: which item is the target, when a waypoint is reached (radius, or the end of
//! the leg passed), DO items, and the end of the mission (see the rules in [`super`]).

use super::params::P;
use super::{Autopilot, Event, HoldTarget, Mode, SEVERITY_INFO, guidance};
use crate::mission::{CMD_DO_CHANGE_SPEED, MissionItem, Ned};
use crate::sensors::Measurements;

impl Autopilot {
    /// Makes `seq` the target: the leg starts at the previous NAV item after home, else at the vehicle.
    pub(super) fn restart_at(&mut self, seq: u16) {
        self.seq = seq;
        let from = usize::from(self.first_seq).min(usize::from(seq));
        self.leg_start = self.items[from..usize::from(seq)].iter().rev().find(|it| it.is_nav()).map(|it| self.home.item_ned(it));
        self.last_path_rad = None;
        self.pending.push(Event::CurrentItem(seq));
    }

    pub(super) fn enter_hold_from_mission(&mut self, why: &str) {
        self.mode = Mode::Hold;
        self.hold = None;
        tracing::info!("{why}");
        self.pending.push(Event::Status { severity: SEVERITY_INFO, text: why.to_string() });
    }

    pub(super) fn last_nav_index(&self) -> Option<usize> {
        self.items.iter().rposition(|it| it.is_nav())
    }

    /// Runs the sequencer: executes DO items, accepts reached waypoints, and returns the heading and
    /// depth commands and the cross-track error for the current leg. Returns None when the mission has
    /// just completed (the mode is then HOLD).
    pub(super) fn sequence(&mut self, m: &Measurements, events: &mut Vec<Event>) -> Option<(f64, f64, f64)> {
        self.started = true;
        // Each pass either returns or advances seq, so this terminates within items.len() passes.
        for _ in 0..=self.items.len() {
            let i = usize::from(self.seq);
            let Some(item) = self.items.get(i).copied() else {
                return self.complete_mission(m, events);
            };
            if item.command == CMD_DO_CHANGE_SPEED {
                if item.param2 > 0.0 {
                    self.cruise_override_mps = Some(f64::from(item.param2));
                    tracing::info!(seq = item.seq, speed_mps = item.param2, "mission DO_CHANGE_SPEED");
                }
                events.push(Event::ItemReached(self.seq));
                if self.advance(events) {
                    continue;
                }
                return self.complete_mission(m, events);
            }
            if !item.is_nav() {
                // validated missions carry no others; skip rather than stall
                events.push(Event::ItemReached(self.seq));
                if self.advance(events) {
                    continue;
                }
                return self.complete_mission(m, events);
            }
            let target = self.home.item_ned(&item);
            let start = *self.leg_start.get_or_insert(Ned { north_m: m.north_m, east_m: m.east_m, down_m: m.depth_m });
            let g = guidance::los(&start, &target, m.north_m, m.east_m, self.params.value(P::LOS_LOOKAHEAD));
            let radius = if item.param2 > 0.0 { f64::from(item.param2) } else { self.params.value(P::WP_RADIUS_M) };
            let horizontal = g.dist_to_end_m <= radius || (g.leg_length_m >= 1.0 && g.along_track_m >= g.leg_length_m);
            let is_last = self.last_nav_index() == Some(i);
            let depth_ok = !is_last || (m.depth_m - target.down_m).abs() <= self.params.value(P::WP_DEPTH_TOL_M);
            if g.leg_length_m >= 1.0 {
                self.last_path_rad = Some(g.path_rad);
            }
            if horizontal && depth_ok {
                events.push(Event::ItemReached(self.seq));
                self.leg_start = Some(target);
                if self.advance(events) {
                    continue;
                }
                return self.complete_mission(m, events);
            }
            self.nav_wp = Some((g.dist_to_end_m, (target.east_m - m.east_m).atan2(target.north_m - m.north_m)));
            return Some((g.heading_cmd_rad, target.down_m, g.cross_track_m));
        }
        self.complete_mission(m, events)
    }

    /// Moves to the next item; false when there is none.
    pub(super) fn advance(&mut self, events: &mut Vec<Event>) -> bool {
        if usize::from(self.seq) + 1 < self.items.len() {
            self.seq += 1;
            events.push(Event::CurrentItem(self.seq));
            true
        } else {
            false
        }
    }

    pub(super) fn complete_mission(&mut self, m: &Measurements, events: &mut Vec<Event>) -> Option<(f64, f64, f64)> {
        self.complete = true;
        let depth = self.last_nav_index().map_or(m.depth_m, |i| self.home.item_ned(&self.items[i]).down_m);
        let heading = self.last_path_rad.unwrap_or(m.yaw_rad);
        self.mode = Mode::Hold;
        self.hold = Some(HoldTarget { heading_rad: heading, depth_m: depth });
        events.push(Event::MissionComplete);
        let text = format!("mission complete: holding heading {:.0} deg, depth {:.1} m", heading.to_degrees(), depth);
        tracing::info!("{text}");
        events.push(Event::Status { severity: SEVERITY_INFO, text });
        None
    }
}

/// The first item the sequencer flies: 1 when seq 0 is a home item in ArduPilot's convention (a
/// NAV_WAYPOINT in frame 0, MAV_FRAME_GLOBAL, as QGC WPL files and MAVProxy carry it), else 0.
/// MAVSDK uploads to PX4-style vehicles without a home item, its first waypoint at seq 0 in frame 6
/// or 3: treating that as home would silently drop the user's first waypoint.
pub fn first_flown_seq(items: &[MissionItem]) -> u16 {
    match items.first() {
        Some(it) if it.is_nav() && it.frame == crate::mission::FRAME_GLOBAL => 1,
        _ => 0,
    }
}
