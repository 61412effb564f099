//! One gate for the time of every timestamped input the control path keeps:
//! LOCAL_POSITION_NED (`time_boot_ms`) and the DVL's bottom- and water-track ODOMETRY
//! (`time_usec`). Each keeps its newest accepted sample as the reference a later one must not go
//! back from; the gate decides, on the vehicle's clock (the `time_boot_ms` of the last accepted
//! ATTITUDE), whether a sample may be taken — and so whether it may become that reference:
//!
//! - **no clock yet** (no ATTITUDE accepted since the start or a time-base restart): rejected. One
//!   ODOMETRY with `time_usec` = 2⁶⁴−1 before the first ATTITUDE would otherwise become the DVL's
//!   reference, and every genuine sample of the run after it would be rejected as going back;
//! - **ahead of the clock** by more than [`ahead_tolerance_ms`] (one ATTITUDE period plus
//!   [`AHEAD_MARGIN_MS`]): rejected. With a 1 s tolerance, frames at +0.99 s would block the
//!   genuine ones; a forward sample the gate lets through holds the genuine ones off for at most
//!   the tolerance (70 ms at 50 Hz: less than one DVL period of 200 ms);
//! - **behind the clock** by more than [`super::control::TIME_JUMP_MS`]: off the timeline, rejected;
//! - **older than the reference**: going back (reordering), rejected;
//! - **the reference's own time**: a copy with the same content is the same sample again (a
//!   lockstep resend of a tick whose answer was lost) and is ignored, counted as a repeat; with
//!   other content it is a duplicate and rejected, so that it cannot replace the sample silently.
//!
//! A rejected sample never becomes the reference.

/// Slack over one ATTITUDE period for a sample dated after the last ATTITUDE [ms]: outside
/// lockstep the vehicle's streams have their own phases, and a sample of the tick after the last
/// ATTITUDE arrives before the next one.
pub(super) const AHEAD_MARGIN_MS: u32 = 50;

/// How far ahead of the last ATTITUDE a sample may be dated [ms]: the ATTITUDE period (the
/// larger of the last measured and the requested one, `SPD_CTRL_HZ`) plus [`AHEAD_MARGIN_MS`],
/// at most the timeline tolerance.
pub(super) fn ahead_tolerance_ms(last_period_ms: Option<u32>, requested_hz: f64) -> u32 {
    let requested = if requested_hz > 0.0 { (1000.0 / requested_hz).ceil() as u32 } else { super::control::TIME_JUMP_MS };
    (last_period_ms.unwrap_or(0).max(requested) + AHEAD_MARGIN_MS).min(super::control::TIME_JUMP_MS)
}

/// The vehicle's clock as the gate reads it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Clock {
    /// `time_boot_ms` of the last accepted ATTITUDE, None before the first (or after a restart).
    pub(super) now_ms: Option<u32>,
    /// [`ahead_tolerance_ms`].
    pub(super) ahead_ms: u32,
}

/// A sample the gate lets through.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Pass {
    /// Newer than the reference: take it.
    New,
    /// The reference again, same content: nothing to do.
    Repeat,
}

/// Why the gate refused a sample (its time in µs and the reference's where it matters).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Refusal {
    NoClock,
    Ahead { clock_ms: u32, tolerance_ms: u32 },
    OffTimeline { clock_ms: u32 },
    Back { newest_us: u64 },
    Duplicate,
}

impl Refusal {
    /// Why, after "<field> = <t>", for the log line.
    pub(super) fn why(&self) -> String {
        match *self {
            Refusal::NoClock => "came before the first ATTITUDE (no vehicle clock to judge it by)".into(),
            Refusal::Ahead { clock_ms, tolerance_ms } => {
                format!("is dated ahead of the vehicle's clock ({clock_ms} ms) by more than {tolerance_ms} ms")
            }
            Refusal::OffTimeline { clock_ms } => format!("is off the ATTITUDE timeline ({clock_ms} ms)"),
            Refusal::Back { newest_us } => format!("went back from {newest_us} µs"),
            Refusal::Duplicate => "is the time of a sample already taken, with other values (duplicate)".into(),
        }
    }
}

/// The gate (module docs): `t_us` of the sample, `newest_us` the reference, `same` whether the
/// sample's content equals the reference's.
pub(super) fn check(t_us: u64, clock: Clock, newest_us: Option<u64>, same: bool) -> Result<Pass, Refusal> {
    let Some(c) = clock.now_ms else { return Err(Refusal::NoClock) };
    let c_us = u64::from(c) * 1000;
    if t_us > c_us.saturating_add(u64::from(clock.ahead_ms) * 1000) {
        return Err(Refusal::Ahead { clock_ms: c, tolerance_ms: clock.ahead_ms });
    }
    if c_us.saturating_sub(t_us) > u64::from(super::control::TIME_JUMP_MS) * 1000 {
        return Err(Refusal::OffTimeline { clock_ms: c });
    }
    match newest_us {
        Some(n) if t_us < n => Err(Refusal::Back { newest_us: n }),
        Some(n) if t_us == n => {
            if same {
                Ok(Pass::Repeat)
            } else {
                Err(Refusal::Duplicate)
            }
        }
        _ => Ok(Pass::New),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CLOCK: Clock = Clock { now_ms: Some(10_000), ahead_ms: 70 };

    #[test]
    fn what_the_gate_lets_through() {
        assert_eq!(check(10_000_000, Clock { now_ms: None, ..CLOCK }, None, false), Err(Refusal::NoClock));
        assert_eq!(check(u64::MAX, CLOCK, None, false), Err(Refusal::Ahead { clock_ms: 10_000, tolerance_ms: 70 }));
        assert_eq!(check(10_990_000, CLOCK, None, false), Err(Refusal::Ahead { clock_ms: 10_000, tolerance_ms: 70 }));
        assert_eq!(check(10_070_000, CLOCK, None, false), Ok(Pass::New), "within the tolerance");
        assert_eq!(check(8_999_999, CLOCK, None, false), Err(Refusal::OffTimeline { clock_ms: 10_000 }));
        assert_eq!(check(9_000_000, CLOCK, None, false), Ok(Pass::New));
        assert_eq!(check(9_900_000, CLOCK, Some(9_950_000), false), Err(Refusal::Back { newest_us: 9_950_000 }));
        assert_eq!(check(9_950_000, CLOCK, Some(9_950_000), true), Ok(Pass::Repeat));
        assert_eq!(check(9_950_000, CLOCK, Some(9_950_000), false), Err(Refusal::Duplicate));
        assert_eq!(check(9_960_000, CLOCK, Some(9_950_000), false), Ok(Pass::New));
    }

    #[test]
    fn the_tolerance_is_one_attitude_period_and_a_margin() {
        assert_eq!(ahead_tolerance_ms(None, 50.0), 70);
        assert_eq!(ahead_tolerance_ms(Some(20), 50.0), 70);
        assert_eq!(ahead_tolerance_ms(Some(250), 50.0), 300, "an autopilot sending ATTITUDE at 4 Hz");
        assert_eq!(ahead_tolerance_ms(None, 1.0), 1000, "capped at the timeline's");
        assert_eq!(ahead_tolerance_ms(Some(5_000), 50.0), 1000);
    }
}
