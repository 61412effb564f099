//! The demo's ground station: the shared `auv_mavlink::gcs::Gcs` (a plain UDP client socket on loopback
//! speaking MAVLink 2 as sysid 255, compid 190, what MAVProxy and QGC use) driven through the demo's
//! start: heartbeats until the vehicle (1/1) is heard, the mission upload protocol
//! (MISSION_COUNT → MISSION_REQUEST_INT/MISSION_REQUEST → MISSION_ITEM_INT … → MISSION_ACK), arming
//! (COMMAND_LONG 400) and MISSION mode (DO_SET_MODE 1/4/4, PX4 AUTO.MISSION). Then the demo listens
//! on it ([`Gcs::recv`]): MISSION_CURRENT, MISSION_ITEM_REACHED, STATUSTEXT, the vehicle's clock
//! (ATTITUDE.time_boot_ms) and the companion's NAMED_VALUE_FLOAT estimates routed by the vehicle. Every
//! wait is bounded.

use std::net::SocketAddr;
use std::time::Duration;

pub use auv_mavlink::gcs::{Gcs, GcsError, Rx};
use auv_sitl::mission::MissionItem;
use mavlink::dialects::common::MavCmd;

use super::DemoError;

/// Binds the ground station, finds the vehicle on `peer` (its `udpin` link), uploads `items`, arms and
/// switches to MISSION; any refusal is a [`DemoError::GcsRefused`] naming the step and the code.
pub async fn start_mission(peer: SocketAddr, items: &[MissionItem]) -> Result<Gcs, DemoError> {
    let mut g = Gcs::bind_loopback(255, 190).await?;
    g.set_peer(peer);
    g.wait_vehicle(20, Duration::from_millis(500)).await?;
    let code = g.upload_mission(items).await?;
    if code != 0 {
        return Err(DemoError::GcsRefused(format!("mission upload refused: MAV_MISSION_RESULT {code}")));
    }
    for (cmd, p, what) in [
        (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0], "arm"),
        // DO_SET_MODE custom, PX4 main mode AUTO (4), sub mode MISSION (4).
        (MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 4.0], "MISSION mode"),
    ] {
        let result = g.command_long(cmd, [p[0], p[1], p[2], 0.0, 0.0, 0.0, 0.0]).await?;
        if result != 0 {
            return Err(DemoError::GcsRefused(format!("{what} refused: MAV_RESULT {result}")));
        }
    }
    Ok(g)
}
