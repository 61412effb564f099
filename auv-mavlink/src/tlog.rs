//! MAVProxy-compatible `.tlog`: records of `[8-byte big-endian µs since the Unix epoch][one raw
//! MAVLink frame]`, no file header. As pymavlink/MAVProxy do, the low 2 bits of the timestamp carry a
//! link number: MAVProxy logs received frames with the master's link number and its own outgoing
//! frames with 3, so [`TlogWriter::write`] takes the link number and the reader returns it.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

/// Link number of frames this program sent (MAVProxy's convention).
pub const LINK_OUTGOING: u8 = 3;
/// Link number of frames received on the first link.
pub const LINK_INCOMING: u8 = 0;

/// The default bound on a `.tlog`'s size, 1 GiB (`--tlog-max-mb 1024`): at 50× with lockstep the
/// vehicle's log grew by 84 MB in 2 min of wall time, so a forgotten long run filled the disk.
pub const DEFAULT_MAX_BYTES: u64 = 1 << 30;

/// A buffered `.tlog` file, of at most `max_bytes`: the record that would pass the bound is not
/// written, the write that finds it returns an error of kind [`std::io::ErrorKind::FileTooLarge`]
/// once (the caller logs it), and every later record is dropped and counted ([`Self::dropped`]).
/// The file stays a valid `.tlog` (whole records only).
#[derive(Debug)]
pub struct TlogWriter {
    out: BufWriter<File>,
    records: u64,
    bytes: u64,
    max_bytes: u64,
    dropped: u64,
}

impl TlogWriter {
    /// A `.tlog` of at most [`DEFAULT_MAX_BYTES`].
    pub fn create(path: &Path) -> std::io::Result<Self> {
        Self::create_capped(path, DEFAULT_MAX_BYTES)
    }

    /// A `.tlog` of at most `max_bytes`.
    pub fn create_capped(path: &Path, max_bytes: u64) -> std::io::Result<Self> {
        Ok(Self { out: BufWriter::new(File::create(path)?), records: 0, bytes: 0, max_bytes, dropped: 0 })
    }

    /// Appends one frame stamped now.
    pub fn write(&mut self, link: u8, frame: &[u8]) -> std::io::Result<()> {
        let us = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_micros() as u64);
        self.write_at(us, link, frame)
    }

    /// Appends one frame with an explicit timestamp (µs since the epoch; its low 2 bits are replaced
    /// by `link & 3`).
    pub fn write_at(&mut self, unix_us: u64, link: u8, frame: &[u8]) -> std::io::Result<()> {
        let len = 8 + frame.len() as u64;
        if self.dropped > 0 || self.bytes + len > self.max_bytes {
            self.dropped += 1;
            if self.dropped == 1 {
                self.out.flush()?;
                return Err(std::io::Error::new(
                    std::io::ErrorKind::FileTooLarge,
                    format!(
                        "the .tlog reached its bound of {} MiB (--tlog-max-mb): recording stops, the file keeps what it has",
                        self.max_bytes >> 20
                    ),
                ));
            }
            return Ok(());
        }
        let ts = (unix_us & !3) | u64::from(link & 3);
        self.bytes += len;
        self.out.write_all(&ts.to_be_bytes())?;
        self.out.write_all(frame)?;
        self.records += 1;
        Ok(())
    }

    pub fn records(&self) -> u64 {
        self.records
    }

    /// Records not written because the file reached its bound.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

impl Drop for TlogWriter {
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

/// One record read back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlogRecord {
    /// µs since the epoch with the link bits cleared.
    pub unix_us: u64,
    pub link: u8,
    pub frame: Vec<u8>,
}

/// Walks a `.tlog` (frames of MAVLink 1 `0xFE` or 2 `0xFD`, with a signature when flagged). Stops at
/// the first record that does not parse (a truncated tail) and returns what came before.
pub fn read_tlog(bytes: &[u8]) -> Vec<TlogRecord> {
    let mut out = Vec::new();
    let mut i = 0;
    while i + 8 < bytes.len() {
        let mut ts = [0u8; 8];
        ts.copy_from_slice(&bytes[i..i + 8]);
        let ts = u64::from_be_bytes(ts);
        let f = &bytes[i + 8..];
        let len = match f.first() {
            Some(0xFD) if f.len() >= 10 => 12 + usize::from(f[1]) + if f[2] & 1 != 0 { 13 } else { 0 },
            Some(0xFE) if f.len() >= 6 => 8 + usize::from(f[1]),
            _ => break,
        };
        if f.len() < len {
            break;
        }
        out.push(TlogRecord { unix_us: ts & !3, link: (ts & 3) as u8, frame: f[..len].to_vec() });
        i += 8 + len;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_with_link_bits() {
        let dir = std::env::temp_dir().join(format!("auv-mavlink-tlog-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let p = dir.join("t.tlog");
        // a minimal v2 frame: magic, len 1, flags 0, 0, seq, sys, comp, id(3), payload(1), crc(2)
        let frame = [0xFD, 1, 0, 0, 7, 1, 191, 0, 0, 0, 42, 0xAA, 0xBB];
        {
            let mut w = TlogWriter::create(&p).unwrap();
            w.write_at(1_700_000_000_000_001, LINK_OUTGOING, &frame).unwrap();
            w.write_at(1_700_000_000_500_000, LINK_INCOMING, &frame).unwrap();
            assert_eq!(w.records(), 2);
        }
        let bytes = std::fs::read(&p).unwrap();
        let r = read_tlog(&bytes);
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].link, 3);
        assert_eq!(r[0].unix_us, 1_700_000_000_000_000);
        assert_eq!(r[1].link, 0);
        assert_eq!(r[1].frame, frame);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_tlog_stops_at_its_bound_with_one_error_and_whole_records() {
        let dir = std::env::temp_dir().join(format!("auv-mavlink-tlog-cap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("t.tlog");
        let frame = [0xFDu8, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 0];
        let mut errors = 0;
        {
            // room for 10 records of 8 + 12 bytes, and a bit
            let mut w = TlogWriter::create_capped(&p, 10 * 20 + 7).unwrap();
            for i in 0..100u64 {
                if let Err(e) = w.write_at(i * 1000, LINK_OUTGOING, &frame) {
                    assert_eq!(e.kind(), std::io::ErrorKind::FileTooLarge);
                    assert!(e.to_string().contains("--tlog-max-mb"), "{e}");
                    errors += 1;
                }
            }
            assert_eq!((w.records(), w.dropped()), (10, 90));
        }
        assert_eq!(errors, 1);
        assert_eq!(std::fs::metadata(&p).unwrap().len(), 200);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
