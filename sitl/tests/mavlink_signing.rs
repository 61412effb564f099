#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! MAVLink 2 signing (`--signing-key`): the vehicle signs what it sends (checked with the mavlink
//! crate's own verification) and accepts only correctly signed frames; unsigned and wrongly signed
//! setpoints are rejected before handling, counted, reported, and the vehicle falls back to its own
//! speed control after SP_TIMEOUT_S.

mod common;

use std::time::Duration;

use auv_sitl::vehicle::SigningCfg;
use common::*;
use mavlink::dialects::common::*;

const KEY: [u8; 32] = {
    let mut k = [0u8; 32];
    let mut i = 0;
    while i < 32 {
        k[i] = i as u8 + 1;
        i += 1;
    }
    k
};
const WRONG: [u8; 32] = [0x5a; 32];

fn status_with(m: &MavMessage, needle: &str) -> Option<String> {
    match m {
        MavMessage::STATUSTEXT(t) => t.text.to_str().ok().filter(|s| s.contains(needle)).map(str::to_string),
        _ => None,
    }
}

/// Streams setpoints from `comp` (every 50 ms wall) until the GCS sees a STATUSTEXT containing `needle`.
async fn stream_until(comp: &mut Client, gcs: &mut Client, x: f32, needle: &str, rounds: usize) -> Option<String> {
    for _ in 0..rounds {
        comp.send(&thrust_setpoint(0, x)).await;
        if let Some(s) = gcs.wait_msg(Duration::from_millis(50), |m| status_with(m, needle)).await {
            return Some(s);
        }
    }
    None
}

#[tokio::test]
async fn signed_setpoints_accepted_unsigned_and_wrong_key_rejected_with_fallback() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let mut comp = Client::bind(1, 191).await;
    gcs.set_signing(Some(signing_data(KEY, 1)));
    comp.set_signing(Some(signing_data(KEY, 2)));
    let mut cfg = config(&[&gcs, &comp]);
    cfg.pace = auv_sitl::vehicle::Pace::RealTime(4.0);
    cfg.signing = Some(SigningCfg { key: KEY, allow_unsigned: false, link_id: 0 });
    let v = start(cfg).await;

    // Everything the vehicle sends is signed, and the mavlink crate's verification accepts it (twice: the
    // replay state of the checker advances, so timestamps strictly increase).
    let checker = mavlink::SigningData::from_config(mavlink::SigningConfig::new(KEY, 0, false, false));
    let wrong_checker = mavlink::SigningData::from_config(mavlink::SigningConfig::new(WRONG, 0, false, false));
    let mut verified = 0;
    for _ in 0..3 {
        let raw = gcs.wait_for(WAIT, |fr, _| (fr.sysid == 1 && fr.compid == 1).then(|| fr.raw.clone())).await.expect("a frame");
        assert_eq!(raw[2] & 0x01, 0x01, "signed flag set");
        assert!(mavlink_verify(&checker, &raw), "the vehicle's signature verifies with mavlink-core");
        assert!(!mavlink_verify(&wrong_checker, &raw), "and not under another key");
        verified += 1;
    }
    assert_eq!(verified, 3);

    gcs.connect().await;
    comp.connect().await;
    assert_eq!(gcs.upload(&table1_items()).await, Some(0), "signed mission upload");
    assert_eq!(gcs.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0., 0., 0., 0., 0., 0.]).await, Some(0));
    assert_eq!(gcs.command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 4.0, 0., 0., 0., 0.]).await, Some(0));

    // 1. Signed setpoints: accepted, the companion is live.
    assert!(stream_until(&mut comp, &mut gcs, 0.6, "live", 100).await.is_some(), "signed setpoints make the companion live");
    let s = v.stats();
    assert_eq!((s.unsigned_rejected, s.bad_signature, s.replay_rejected), (0, 0, 0), "{s:?}");

    // 2. Unsigned setpoints from the same ids: rejected (reported, naming the reason), counted, and the
    //    vehicle falls back to its own speed control.
    let keep = comp.take_signing();
    let rej = stream_until(&mut comp, &mut gcs, 0.6, "Rejected: unsigned", 100).await;
    assert!(rej.as_deref().is_some_and(|t| t.contains("1/191")), "{rej:?}");
    let stale = stream_until(&mut comp, &mut gcs, 0.6, "stale", 200).await;
    assert!(stale.as_deref().is_some_and(|t| t.contains("own speed")), "{stale:?}");
    let s = v.stats();
    assert!(s.unsigned_rejected >= 2, "{s:?}");
    assert_eq!(s.bad_signature, 0, "{s:?}");

    // Signed again: live again.
    comp.set_signing(keep);
    assert!(stream_until(&mut comp, &mut gcs, 0.6, "live", 100).await.is_some(), "resumes with signed setpoints");
    // (By now the texts have spent the GCS link's STATUSTEXT bucket: the wrong-key phase's texts wait
    // in its queue, in order, and arrive at 2 per wall second; none is dropped.)

    // 3. Wrong key: rejected as bad signature, counted, fallback.
    comp.set_signing(Some(signing_data(WRONG, 2)));
    let rej = stream_until(&mut comp, &mut gcs, 0.6, "Rejected: bad signature", 100).await;
    assert!(rej.is_some());
    let stale = stream_until(&mut comp, &mut gcs, 0.6, "stale", 200).await;
    assert!(stale.is_some(), "falls back under a wrong-key companion; {:?}", v.stats());
    let s = v.stats();
    assert!(s.bad_signature >= 2, "{s:?}");
    let summary = v.shutdown().await.expect("stops");
    eprintln!("signing stats: {:?}", summary.stats);
}

#[tokio::test]
async fn replayed_frame_is_rejected_and_allow_unsigned_accepts_plain_frames() {
    init_tracing();
    let mut gcs = Client::bind(255, 190).await;
    let mut cfg = config(&[&gcs]);
    cfg.signing = Some(SigningCfg { key: KEY, allow_unsigned: true, link_id: 0 });
    let v = start(cfg).await;
    gcs.connect().await; // unsigned heartbeat: accepted under allow_unsigned
    // Unsigned command: answered.
    assert_eq!(gcs.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0., 0., 0., 0., 0., 0.]).await, Some(0));
    // A signed frame sent twice: the second is a replay.
    let sd = signing_data(KEY, 3);
    let plain = gcs.enc.encode(&Client::command_long_msg(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0, 0., 0., 0., 0., 0., 0.]));
    let signed = mavlink_sign(&sd, &plain);
    gcs.send_bytes(&signed).await;
    assert_eq!(gcs.wait_ack(400).await, Some(0));
    gcs.send_bytes(&signed).await;
    let rej = gcs.wait_msg(WAIT, |m| status_with(m, "Rejected: replayed")).await;
    assert!(rej.is_some());
    // Wrongly signed: still rejected under allow_unsigned.
    let bad = mavlink_sign(&signing_data(WRONG, 3), &plain);
    gcs.send_bytes(&bad).await;
    let rej = gcs.wait_msg(WAIT, |m| status_with(m, "Rejected: bad signature")).await;
    assert!(rej.is_some());
    let s = v.stats();
    assert_eq!((s.unsigned_rejected, s.replay_rejected, s.bad_signature), (0, 1, 1), "{s:?}");
    v.shutdown().await.expect("stops");
}
