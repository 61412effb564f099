//! What `auvspeed run` prints when it stops: the counters of [`CompanionStats`] as a few lines a
//! person reads (the `Debug` form stays in the log at debug level).

use std::fmt;

use super::CompanionStats;

impl fmt::Display for CompanionStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = self;
        writeln!(
            f,
            "control steps {} ({} observer updates, {} predictions, {} observer errors), {} strategy switches ({} in the mission)",
            s.control_steps, s.observer_updates, s.observer_predictions, s.observer_errors, s.strategy_switches, s.mission_switches
        )?;
        writeln!(
            f,
            "setpoints sent {} (held {}, abandoned {}), NAMED_VALUE_FLOAT {}, heartbeats {}",
            s.setpoints_sent, s.setpoints_held, s.setpoints_abandoned, s.nvf_sent, s.heartbeats_sent
        )?;
        writeln!(
            f,
            "inputs: {} frames; rejected: {} telemetry samples, {} duplicate ATTITUDE, {} undecodable, {} from other peers, {} PARAM_SET refused",
            s.frames_in, s.rejected_samples, s.duplicate_samples, s.undecodable, s.ignored_foreign, s.param_sets_refused
        )?;
        let d = &s.dvl;
        writeln!(
            f,
            "DVL: bottom track {} locked, {} unlocked, {} rejected, {} repeats, {} lock losses; water track {} ok, {} invalid, {} rejected; steps with DVL {}, gyros only {}, water track {}",
            d.samples,
            d.unlocked,
            d.rejected,
            d.repeats,
            d.lock_losses,
            d.water_samples,
            d.water_invalid,
            d.water_rejected,
            d.steps_full,
            d.steps_gyros,
            d.steps_water
        )?;
        if s.aid.sent > 0 {
            writeln!(f, "aiding: {} ODOMETRY sent over {} dropouts", s.aid.sent, s.aid.episodes)?;
        }
        write!(
            f,
            "link: {} losses, {} reconnects, {} stale periods ({} resumed), {} interval requests, {} parameter requests",
            s.link_losses, s.reconnects, s.stale_events, s.resumes, s.interval_requests, s.param_requests
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_exit_summary_is_lines_a_person_reads() {
        let mut s = CompanionStats { control_steps: 1200, setpoints_sent: 1190, rejected_samples: 3, link_losses: 1, ..Default::default() };
        s.dvl.samples = 400;
        let text = s.to_string();
        assert!(!text.contains("CompanionStats") && !text.contains('{'), "{text}");
        assert!(text.starts_with("control steps 1200 "), "{text}");
        assert!(text.contains("setpoints sent 1190 ") && text.contains("rejected: 3 telemetry samples"), "{text}");
        assert!(text.contains("DVL: bottom track 400 locked") && text.contains("link: 1 losses"), "{text}");
        assert!(!text.contains("aiding"), "no aiding line without aiding: {text}");
        assert!(text.lines().count() <= 6, "{text}");
    }
}
