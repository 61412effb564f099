//! QGC WPL 110 mission files (what pymavlink `mavwp`, MAVProxy `wp load` and QGroundControl read):
//! a `QGC WPL 110` header line, then one tab- (or space-) separated line per item:
//! `seq current frame command p1 p2 p3 p4 x/lat y/lon z/alt autocontinue`, lat/lon in degrees
//! (truncated to 1e-7° like pymavlink), z in metres in the item's frame (depth is negative).
//! Used by `--mission` and by the tests' ground-station client. [`load_mission`] also reads
//! QGroundControl `.plan` files ([`super::qgc_plan`]).

use std::path::Path;

use crate::mission::{MissionItem, deg_to_e7};

#[derive(Debug, thiserror::Error)]
pub enum WplError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("line {line}: {reason}")]
    Parse { line: usize, reason: String },
    /// A QGroundControl `.plan` file ([`super::qgc_plan`]): `at` names the item and field.
    #[error("{at}: {reason}")]
    Plan { at: String, reason: String },
    /// An error of the file's content, with the file's path ([`load_wpl`]).
    #[error("{path}: {source}")]
    InFile { path: String, source: Box<WplError> },
}

/// Parses the text of a WPL file.
pub fn parse_wpl(text: &str) -> Result<Vec<MissionItem>, WplError> {
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    match lines.next() {
        Some((_, h)) if h.trim().starts_with("QGC WPL 110") || h.trim().starts_with("QGC WPL 100") => {}
        Some((i, h)) => return Err(WplError::Parse { line: i + 1, reason: format!("header `{}` is not `QGC WPL 110`", h.trim()) }),
        None => return Err(WplError::Parse { line: 1, reason: "empty file".into() }),
    }
    let mut items = Vec::new();
    for (i, l) in lines {
        let line = i + 1;
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.len() != 12 {
            return Err(WplError::Parse { line, reason: format!("expected 12 fields, found {}", f.len()) });
        }
        let int = |k: usize, name: &str| -> Result<i64, WplError> {
            f[k].parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && v.fract() == 0.0)
                .map(|v| v as i64)
                .ok_or_else(|| WplError::Parse { line, reason: format!("{name} `{}` is not an integer", f[k]) })
        };
        let num = |k: usize, name: &str| -> Result<f64, WplError> {
            f[k].parse::<f64>().map_err(|_| WplError::Parse { line, reason: format!("{name} `{}` is not a number", f[k]) })
        };
        let seq = int(0, "seq")?;
        let seq = u16::try_from(seq).map_err(|_| WplError::Parse { line, reason: format!("seq {seq} out of range") })?;
        if usize::from(seq) != items.len() {
            return Err(WplError::Parse { line, reason: format!("seq {seq} out of order (expected {})", items.len()) });
        }
        let frame = u8::try_from(int(2, "frame")?).map_err(|_| WplError::Parse { line, reason: "frame out of range".into() })?;
        let command = u16::try_from(int(3, "command")?).map_err(|_| WplError::Parse { line, reason: "command out of range".into() })?;
        let lat = num(8, "x (latitude)")?;
        let lon = num(9, "y (longitude)")?;
        let e7 = |v: f64, name: &str| deg_to_e7(v).ok_or_else(|| WplError::Parse { line, reason: format!("{name} {v} not representable") });
        items.push(MissionItem {
            seq,
            frame,
            command,
            current: int(1, "current")? != 0,
            autocontinue: int(11, "autocontinue")? != 0,
            param1: num(4, "param1")? as f32,
            param2: num(5, "param2")? as f32,
            param3: num(6, "param3")? as f32,
            param4: num(7, "param4")? as f32,
            x: e7(lat, "x (latitude)")?,
            y: e7(lon, "y (longitude)")?,
            z: num(10, "z (altitude)")? as f32,
        });
    }
    Ok(items)
}

pub fn load_wpl(path: &Path) -> Result<Vec<MissionItem>, WplError> {
    let text = auv_mavlink::input::read_capped_string(path).map_err(|source| WplError::Io { path: path.display().to_string(), source })?;
    parse_wpl(&text).map_err(|e| WplError::InFile { path: path.display().to_string(), source: Box::new(e) })
}

/// Reads a mission file: a QGroundControl `.plan` (JSON: the file's first character other than
/// white space is `{`) or a WPL 110 file. Errors name the file, then the line (WPL) or the item and
/// field (`.plan`).
pub fn load_mission(path: &Path) -> Result<Vec<MissionItem>, WplError> {
    let text = auv_mavlink::input::read_capped_string(path).map_err(|source| WplError::Io { path: path.display().to_string(), source })?;
    let items = if text.trim_start().starts_with('{') { super::qgc_plan::parse_plan(&text) } else { parse_wpl(&text) };
    items.map_err(|e| WplError::InFile { path: path.display().to_string(), source: Box::new(e) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_wpl() {
        let t = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t36.8\t-121.9\t0\t1\n1\t0\t3\t16\t0\t2\t0\t0\t36.80090111\t-121.9\t-170.0\t1\n";
        let items = parse_wpl(t).unwrap();
        assert_eq!(items.len(), 2);
        assert_eq!(items[1].x, 368_009_011);
        assert_eq!(items[1].z, -170.0);
        assert!(parse_wpl("QGC WPL 110\n0 1 0 16\n").is_err());
    }
}
