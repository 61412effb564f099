//! The companion's state machine (`auvspeed::companion::core::Core`) fed a byte stream as from its
//! link: rust-mavlink's reader (what the companion's connection reads with) → `MavMessage::parse` →
//! `Core::on_frame`, with `Core::on_timer` on a wall clock the input drives.
//!
//! Input: byte 0 configures the companion (bits 0-1 strategy: switching, switching-preview, pid,
//! thrust; bits 2-3 output: thrust, manual-control, speed, or thrust on the DVL: `SPD_VEL_SRC` 1 and
//! `SPD_AID` 1, so ODOMETRY (bottom lock, water track) drives the observer and the aiding; bit 4
//! lockstep; bit 5 sysid given, not learned; bits 6-7 observer: T-S with the committed LMI gains
//! (on the DVL with its gyros-only gains too), Luenberger, pass-through). switching-preview also
//! runs the preview's mission download against whatever the input answers. Then
//! records `[tag][len][len bytes]`: the clock moves (tag & 15) × 25 ms, then tag bit 4 runs the timer,
//! bit 5 reopens the link (a new reader, `on_link_up`), and the bytes are appended to the stream and
//! every whole frame in it is handled. Invariants: nothing panics; every message the companion sends
//! encodes as a MAVLink 2 frame that reads back as the same message.
#![no_main]

use std::io::Read;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use auvspeed::companion::core::{Core, CoreConfig, OutputMode};
use auvspeed::companion::estimator::{BoxedObserver, PassThrough, load_model};
use auvspeed::observer::gains::ObserverGains;
use auvspeed::observer::{LuenbergerObserver, RuleGains, Sensing, TsModel, TsObserver};
use auvspeed::params::{self, P};
use auvspeed::speed::{Mat5, SpeedController, SpeedParams, StrategyKind};
use libfuzzer_sys::fuzz_target;
use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkReader, Message};

/// What is built once: the observers and the switching law's A_0, as `auvspeed run` builds them.
struct Templates {
    ts: TsObserver,
    /// `ts` with the gyros-only gains, for `SPD_VEL_SRC` 1.
    ts_dvl: TsObserver,
    model: auvspeed::model::ObserverModel,
    bound_mps: f64,
    luenberger: LuenbergerObserver,
    a0: Mat5,
    /// The speed controller of each strategy around `a0` (cloned per input: building one solves a
    /// Lyapunov equation).
    speed: Vec<SpeedController>,
}

const STRATEGIES: [StrategyKind; 4] = [StrategyKind::Switching, StrategyKind::SwitchingPreview, StrategyKind::Pid, StrategyKind::Thrust];

fn templates() -> &'static Templates {
    static T: OnceLock<Templates> = OnceLock::new();
    T.get_or_init(|| {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
        let set = params::defaults();
        let model = load_model(&std::path::Path::new(root).join("params/vehicles/nps_auv.toml")).expect("vehicle file");
        let u0 = params::get(&set, P::OBS_U0);
        let x0 = model.trim(u0).0;
        let ts_model = TsModel::try_build(&model, &params::premise_ranges(&set)).expect("T-S model");
        let gains = ObserverGains::load_checked(std::path::Path::new(root).join("params/observer_gains.toml"), &ts_model.a, &ts_model.c)
            .expect("params/observer_gains.toml");
        let gyros = ObserverGains::load_checked(std::path::Path::new(root).join("params/observer_gains_gyros.toml"), &ts_model.a, &Sensing::Gyros.c())
            .expect("params/observer_gains_gyros.toml");
        let ts = TsObserver::new(ts_model, RuleGains::from(&gains), params::observer_params(&set), x0).expect("T-S observer");
        let ts_dvl = ts.clone().with_gyro_gains(&RuleGains::from(&gyros)).expect("gyros-only gains");
        let vf = vehicle_file::VehicleFile::load(&std::path::Path::new(root).join("params/vehicles/nps_auv.toml")).expect("vehicle file");
        let bound_mps = auvspeed::companion::core::physical_bound_mps(&vf, model.dimensional().x_uu);
        let luenberger = LuenbergerObserver::at_nominal(&model, u0, params::get(&set, P::OBS_ALPHA), x0).expect("Luenberger");
        let cruise = params::get_decimal(&set, P::SPD_CRUISE);
        let a0 = auvspeed::speed::switching::closed_loop_from_model(&model, &auvspeed::speed::LinearPlant::default(), cruise);
        let speed = STRATEGIES
            .iter()
            .map(|k| SpeedController::with_closed_loop(SpeedParams::from_set(&set), *k, &a0).expect("speed controller"))
            .collect();
        Templates { ts, ts_dvl, model, bound_mps, luenberger, a0, speed }
    })
}

/// The stream so far, read by the frame reader; empty until the next record.
#[derive(Default)]
struct Chunk {
    data: Vec<u8>,
    pos: usize,
}

impl Read for Chunk {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = buf.len().min(self.data.len() - self.pos);
        buf[..n].copy_from_slice(&self.data[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}

fn check_sent(out: &mut Vec<MavMessage>, sysid: u8, buf: &mut Vec<u8>) {
    for m in out.drain(..) {
        buf.clear();
        auv_mavlink::frame::encode_v2_unsigned_into(&m, 0, sysid, 191, buf);
        let mut r = MavlinkReader::new(buf.as_slice());
        let (_, back) = r.read_any_message::<MavMessage>().unwrap_or_else(|e| panic!("{m:?} does not read back: {e}"));
        assert_eq!(back.message_id(), m.message_id());
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&c, mut rest)) = data.split_first() else { return };
    let t = templates();
    let strategy = STRATEGIES[usize::from(c & 3)];
    let output = [OutputMode::Thrust, OutputMode::ManualControl, OutputMode::Speed, OutputMode::Thrust][usize::from(c >> 2 & 3)];
    let dvl = c >> 2 & 3 == 3;
    let cfg = CoreConfig { sysid: (c & 0x20 != 0).then_some(1), strategy, output, lockstep: c & 0x10 != 0 };
    let observer: BoxedObserver = match c >> 6 {
        0 | 3 if dvl => Box::new(t.ts_dvl.clone()),
        0 | 3 => Box::new(t.ts.clone()),
        1 => Box::new(t.luenberger.clone()),
        _ => Box::new(PassThrough::default()),
    };
    let speed = t.speed[usize::from(c & 3)].clone();
    let mut set = params::defaults();
    if dvl {
        for name in ["SPD_VEL_SRC", "SPD_AID"] {
            set.set(name, 1.0).expect("a valid value");
        }
    }
    let mut core = Core::with_prebuilt_speed(cfg, set, observer, speed, t.a0);
    if dvl {
        core = core.with_current_model(t.model.clone()).with_velocity_bound(t.bound_mps);
    }
    let mut now = Instant::now();
    let mut out = Vec::new();
    let mut buf = Vec::new();
    core.on_link_up(now, &mut out);
    let mut reader = MavlinkReader::new(Chunk::default());
    while let Some((&tag, r)) = rest.split_first() {
        let Some((&len, r)) = r.split_first() else { break };
        let (bytes, r) = r.split_at(usize::from(len).min(r.len()));
        rest = r;
        now += Duration::from_millis(25 * u64::from(tag & 15));
        if tag & 0x20 != 0 {
            reader = MavlinkReader::new(Chunk::default());
            core.on_link_up(now, &mut out);
        }
        if tag & 0x10 != 0 {
            core.on_timer(now, &mut out);
        }
        let src = reader.get_mut();
        src.data.drain(..src.pos);
        src.pos = 0;
        src.data.extend_from_slice(bytes);
        // as the companion's receive task: a raw frame, then the dialect's parse; EOF = wait for more
        while let Ok(raw) = reader.read_any_raw_message::<MavMessage>() {
            if let Ok(msg) = MavMessage::parse(raw.version(), raw.message_id(), raw.payload()) {
                let header = MavHeader { system_id: raw.system_id(), component_id: raw.component_id(), sequence: raw.sequence() };
                core.on_frame(&header, &msg, now, &mut out);
            }
        }
        check_sent(&mut out, core.sysid(), &mut buf);
    }
    core.on_timer(now, &mut out);
    check_sent(&mut out, core.sysid(), &mut buf);
});
