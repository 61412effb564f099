//! `.tlog` writer (MAVProxy/pymavlink format): records of an 8-byte big-endian timestamp [µs since the
//! Unix epoch] followed by one raw frame, no file header.
//!
//! Timestamp = the wall-clock time at vehicle start + the *simulated* time of the record, so records are
//! monotonic and spaced like the simulation at any `--speedup`, and still look like dates to
//! `mavlogdump.py`. Its low 2 bits carry the link number, as MAVProxy does: frames received on link
//! *k* get `k & 3` (links 0..=2; higher links share 2), frames this vehicle sends get 3 (logged once per
//! frame, not per destination). Forwarded frames are logged once, as received.

//! The record format is `auv-mavlink`'s [`TlogWriter`], shared with the companion; this wrapper adds
//! the simulated-time stamping and stops logging (once, loudly) on the first write error, or when the
//! file reaches its bound (`--tlog-max-mb`, 1 GiB by default).

use std::path::Path;

use auv_mavlink::tlog::{LINK_OUTGOING, TlogWriter};

pub struct Tlog {
    w: TlogWriter,
    epoch_us: u64,
    failed: bool,
}

impl Tlog {
    /// A `.tlog` of at most `max_bytes` (`--tlog-max-mb`): past it logging stops as on a write error.
    pub fn create(path: &Path, epoch_us: u64, max_bytes: u64) -> std::io::Result<Self> {
        Ok(Self { w: TlogWriter::create_capped(path, max_bytes)?, epoch_us, failed: false })
    }

    /// `link`: the receiving link, or `None` for frames this vehicle sends.
    pub fn record(&mut self, sim_us: u64, link: Option<usize>, frame: &[u8]) {
        if self.failed {
            return;
        }
        let tag = link.map_or(LINK_OUTGOING, |l| l.min(2) as u8);
        if let Err(e) = self.w.write_at(self.epoch_us + sim_us, tag, frame) {
            tracing::error!("tlog write failed, logging stops: {e}");
            self.failed = true;
        }
    }

    pub fn flush(&mut self) {
        if let Err(e) = self.w.flush() {
            tracing::error!("tlog flush: {e}");
        }
    }
}
