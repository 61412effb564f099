//! For the fuzz targets only (`fuzz/`, feature `fuzzing`): the vehicle core fed byte streams on its
//! own thread, without sockets, threads, sleeps or files, so one fuzz input is a few microseconds.
//!
//! [`VehicleHarness`] owns a [`Core`] with up to [`MAX_PORTS`] endpoints on two links. Bytes pushed
//! to a port go through that endpoint's `FrameScanner` in stream mode (as from a TCP client or a
//! serial port: frames split across pushes, garbage between them) and every frame is handled at
//! once, as the vehicle thread handles what its link tasks send: signing check, router, protocol
//! handlers. [`VehicleHarness::advance`] runs one control period (physics, events, streams).
//! [`VehicleHarness::check`] drains what the vehicle sent and checks the invariants a fuzz input must
//! not break: every frame sent scans back as one whole frame, the vehicle's own are CRC-valid frames
//! of the common dialect that decode (but the ACKs that echo a request's raw ids), and the router's
//! table stays within [`super::router::MAX_ROUTES`].

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use super::core::Core;
use super::link::{EndpointId, EpTx, Inbound, MemQueue};
use super::stats::LinkStats;
use super::{Pace, SigningCfg, VehicleConfig, VehicleError};
use crate::sim::{Sim, SimConfig};
use auv_mavlink::frame::{Frame, FrameScanner, ScanStats};
use mavlink::MessageData;
use mavlink::dialects::common::{COMMAND_ACK_DATA, MISSION_ACK_DATA};
use vehicle_file::VehicleFile;

/// Most endpoints of a harness.
pub const MAX_PORTS: usize = 4;
/// Messages the vehicle builds from raw bytes to echo an id of the request (`commands.rs`,
/// `mission_proto.rs`): COMMAND_ACK.command, MISSION_ACK.mission_type. They need not decode.
const RAW_ECHO: [u32; 2] = [COMMAND_ACK_DATA::ID, MISSION_ACK_DATA::ID];
/// The signing key of [`HarnessOptions::signing`].
pub const KEY: [u8; 32] = [0x5a; 32];

/// The workspace's `params/vehicles/nps_auv.toml`, read once (parsing it per input would be most of
/// an input's time).
fn vehicle() -> Result<&'static VehicleFile, VehicleError> {
    static V: OnceLock<Result<VehicleFile, String>> = OnceLock::new();
    V.get_or_init(|| VehicleFile::load(&SimConfig::default_nps_auv().vehicle_file).map_err(|e| e.to_string()))
        .as_ref()
        .map_err(|e| VehicleError::Sim(e.clone()))
}

/// How the vehicle under test is configured.
#[derive(Debug, Clone, Copy, Default)]
pub struct HarnessOptions {
    /// Endpoints (1..=[`MAX_PORTS`]); port k is on link k % 2.
    pub ports: usize,
    /// MAVLink 2 signing with [`KEY`].
    pub signing: bool,
    /// With `signing`: unsigned frames accepted.
    pub allow_unsigned: bool,
    /// Lockstep on (its wall-time wait is never taken: [`VehicleHarness::advance`] is the clock).
    pub lockstep: bool,
}

/// The vehicle core and its endpoints (module docs).
pub struct VehicleHarness {
    core: Core,
    /// The current endpoint id of each port, and its stream scanner.
    ports: Vec<(EndpointId, FrameScanner)>,
    next_ep: EndpointId,
    stats: Arc<LinkStats>,
    frames: Vec<Frame>,
    out: Vec<u8>,
}

impl VehicleHarness {
    /// A vehicle with the workspace's `params/vehicles/nps_auv.toml` and `opts`; its ports are up and
    /// greeted.
    pub fn new(opts: HarnessOptions) -> Result<Self, VehicleError> {
        let mut cfg = VehicleConfig::new(Vec::new(), SimConfig::default_nps_auv());
        cfg.pace = Pace::Max;
        cfg.lockstep = opts.lockstep.then_some(Duration::ZERO);
        cfg.lockstep_start = Duration::ZERO;
        cfg.signing = opts.signing.then_some(SigningCfg { key: KEY, allow_unsigned: opts.allow_unsigned, link_id: 0 });
        let stats = Arc::new(LinkStats::default());
        let (_, rx) = super::inbound::channel(1, stats.clone());
        let sim = Sim::with_vehicle(cfg.sim.clone(), vehicle()?).map_err(|e| VehicleError::Sim(e.to_string()))?;
        let mut core = Core::with_sim(cfg, sim, 2, rx, stats.clone(), Arc::new(AtomicBool::new(false)))?;
        core.warn_unpaced = false;
        core.lockstep.resend = false;
        core.begin();
        let mut h = VehicleHarness { core, ports: Vec::new(), next_ep: 1, stats, frames: Vec::new(), out: Vec::new() };
        for k in 0..opts.ports.clamp(1, MAX_PORTS) {
            let ep = h.up(k);
            h.ports.push((ep, FrameScanner::new()));
        }
        Ok(h)
    }

    /// Endpoints.
    pub fn ports(&self) -> usize {
        self.ports.len()
    }

    fn up(&mut self, port: usize) -> EndpointId {
        let ep = self.next_ep;
        self.next_ep += 1;
        let desc = format!("fuzz port {port}");
        self.core.handle_inbound(Inbound::Up {
            ep,
            link: port % 2,
            tx: EpTx::Memory(MemQueue::new(super::peers::EP_QUEUE_FRAMES, self.stats.clone())),
            desc,
        });
        ep
    }

    /// Bytes from the peer of `port` (modulo the number of ports), scanned as a stream and handled.
    pub fn push(&mut self, port: usize, bytes: &[u8]) {
        let k = port % self.ports.len();
        let (ep, scanner) = &mut self.ports[k];
        let ep = *ep;
        scanner.push_stream(bytes, &*self.stats, &mut self.frames);
        for frame in std::mem::take(&mut self.frames) {
            self.core.handle_inbound(Inbound::Frame { ep, frame });
        }
    }

    /// The peer of `port` disconnects and a new one connects in its place (a new endpoint).
    pub fn reconnect(&mut self, port: usize) {
        let k = port % self.ports.len();
        let old = self.ports[k].0;
        self.core.handle_inbound(Inbound::Down { ep: old });
        let ep = self.up(k);
        self.ports[k] = (ep, FrameScanner::new());
    }

    /// One control period; false when the run is over.
    pub fn advance(&mut self) -> bool {
        self.core.advance()
    }

    /// Drains every port's queue; each frame the vehicle sent (or forwarded) must scan back as exactly
    /// one frame. Frames of the vehicle's own (sysid, compid 1 or 158, its DVL) must be CRC-valid and decode. Returns
    /// the frames drained, or what is wrong.
    pub fn check(&mut self) -> Result<usize, String> {
        let own = [(self.core.sysid, super::core::COMPID), (self.core.sysid, super::dvl_out::DVL_COMPID)];
        let mut n = 0;
        let scan = ScanStats::default();
        for k in 0..self.ports.len() {
            let ep = self.ports[k].0;
            let Some(e) = self.core.router.eps.get_mut(&ep) else { return Err(format!("port {k}: endpoint {ep} not in the router")) };
            let EpTx::Memory(q) = &mut e.tx else { return Err(format!("port {k}: not a memory endpoint")) };
            while q.pop_into(&mut self.out) {
                n += 1;
                let mut frames = Vec::new();
                FrameScanner::new().push_datagram(&self.out, &scan, &mut frames);
                let [f] = frames.as_slice() else {
                    return Err(format!("port {k}: a frame sent scans as {} frames: {:02x?}", frames.len(), self.out));
                };
                if f.raw != self.out {
                    return Err(format!("port {k}: trailing bytes after a frame sent: {:02x?}", self.out));
                }
                if own.contains(&(f.sysid, f.compid)) {
                    if !f.known {
                        return Err(format!("port {k}: the vehicle sent message id {} the dialect does not know", f.msgid));
                    }
                    // COMMAND_ACK and MISSION_ACK are built raw to echo the requester's command id or
                    // mission type, which may be one the dialect's enums lack (as ArduPilot answers)
                    if let Err(e) = f.decode()
                        && !RAW_ECHO.contains(&f.msgid)
                    {
                        return Err(format!("port {k}: the vehicle sent message id {} that does not decode: {e}", f.msgid));
                    }
                }
            }
        }
        let routes = self.core.router.route_count();
        if routes > super::router::MAX_ROUTES {
            return Err(format!("{routes} routes > MAX_ROUTES"));
        }
        Ok(n)
    }
}
