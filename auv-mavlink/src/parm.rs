//! ArduPilot / MAVProxy `.parm` files: one `NAME VALUE` per line.
//!
//! Accepted, as `pymavlink.mavparm.load` accepts them: `#` starts a comment (whole line or after the
//! value), blank lines, any run of spaces/tabs between name and value, and Mission Planner's
//! `NAME,VALUE` (commas are read as spaces). Not accepted: QGroundControl's 5-column `.params`
//! (pymavlink cannot load it either), a missing value, extra columns, a non-numeric or non-finite
//! value, a name longer than 16 characters, a name given twice (names are case-insensitive; the
//! error names both lines: pymavlink and MAVProxy keep the last value silently, so a tuned value
//! further up the file is lost without a word). Applying a file to a [`ParamSet`] adds two checks: an
//! unknown name and an out-of-range value are errors. Every error carries the 1-based line number
//! and the file name, and a file is applied all-or-nothing.

use std::path::Path;

use crate::params::{ParamError, ParamSet};

/// One `NAME VALUE` line.
#[derive(Debug, Clone, PartialEq)]
pub struct ParmEntry {
    /// 1-based line number.
    pub line: usize,
    pub name: String,
    pub value: f32,
}

/// What is wrong with a line.
#[derive(Debug, Clone, PartialEq)]
pub enum ParmErrorKind {
    /// Not `NAME VALUE`.
    Syntax(String),
    /// The name is not in the table.
    Unknown(String),
    /// The value is outside the parameter's range.
    OutOfRange(ParamError),
    /// The name was already set on line `first` (the error's line is the second one).
    Duplicate { name: String, first: usize },
}

/// A `.parm` file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ParmError {
    #[error("{origin}: cannot read: {source}")]
    Io {
        origin: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{origin}:{line}: {}", describe(.kind))]
    Line { origin: String, line: usize, kind: ParmErrorKind },
}

fn describe(k: &ParmErrorKind) -> String {
    match k {
        ParmErrorKind::Syntax(s) => s.clone(),
        ParmErrorKind::Unknown(n) => format!("unknown parameter {n}"),
        ParmErrorKind::OutOfRange(e) => e.to_string(),
        ParmErrorKind::Duplicate { name, first } => format!("{name} is set again (first set on line {first}); keep one of the two lines"),
    }
}

impl ParmError {
    /// The 1-based line of a line error.
    pub fn line(&self) -> Option<usize> {
        match self {
            ParmError::Line { line, .. } => Some(*line),
            ParmError::Io { .. } => None,
        }
    }
}

/// Parses the text of a `.parm` file (`origin` names it in errors).
pub fn parse_parm(text: &str, origin: &str) -> Result<Vec<ParmEntry>, ParmError> {
    let mut out: Vec<ParmEntry> = Vec::new();
    let mut seen = std::collections::HashMap::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let err = |reason: String| ParmError::Line { origin: origin.to_string(), line, kind: ParmErrorKind::Syntax(reason) };
        let body = raw.split('#').next().unwrap_or("").replace(',', " ");
        let mut it = body.split_whitespace();
        let Some(name) = it.next() else { continue };
        let Some(value) = it.next() else {
            return Err(err(format!("`{}`: expected NAME VALUE", raw.trim())));
        };
        if let Some(extra) = it.next() {
            return Err(err(format!("`{}`: unexpected `{extra}` after the value (expected NAME VALUE)", raw.trim())));
        }
        if name.len() > 16 || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(err(format!("`{name}`: a parameter name is 1..=16 characters of A-Z, 0-9 and _")));
        }
        let v: f32 = value.parse().map_err(|_| err(format!("{name}: value `{value}` is not a number")))?;
        if !v.is_finite() {
            return Err(err(format!("{name}: value `{value}` is not finite")));
        }
        let name = name.to_ascii_uppercase();
        if let Some(&first) = seen.get(&name) {
            return Err(ParmError::Line { origin: origin.to_string(), line, kind: ParmErrorKind::Duplicate { name, first } });
        }
        seen.insert(name.clone(), line);
        out.push(ParmEntry { line, name, value: v });
    }
    Ok(out)
}

impl ParamSet {
    /// Applies the text of a `.parm` file: all lines or none. Returns the number of values set.
    pub fn apply_parm_str(&mut self, text: &str, origin: &str) -> Result<usize, ParmError> {
        let entries = parse_parm(text, origin)?;
        let mut next = self.clone();
        for e in &entries {
            let line_err = |kind| ParmError::Line { origin: origin.to_string(), line: e.line, kind };
            if next.index_of(&e.name).is_none() {
                return Err(line_err(ParmErrorKind::Unknown(e.name.clone())));
            }
            next.set(&e.name, e.value).map_err(|pe| line_err(ParmErrorKind::OutOfRange(pe)))?;
        }
        *self = next;
        Ok(entries.len())
    }

    /// Reads and applies a `.parm` file (see [`ParamSet::apply_parm_str`]).
    pub fn load_parm_file(&mut self, path: &Path) -> Result<usize, ParmError> {
        let origin = path.display().to_string();
        let text = crate::input::read_capped_string(path).map_err(|source| ParmError::Io { origin: origin.clone(), source })?;
        self.apply_parm_str(&text, &origin)
    }

    /// The set as a `.parm` text (MAVProxy's `%-16.16s %f` layout, with the description as comment).
    pub fn to_parm_string(&self) -> String {
        let mut s = String::new();
        for (d, v) in self.iter() {
            s.push_str(&format!("{:<16} {:<12} # [{}] {} (range {} .. {})\n", d.name, v, d.unit, d.description, d.min, d.max));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::ParamDef;

    static T: &[ParamDef] = &[
        ParamDef { name: "SPD_CRUISE", unit: "m/s", min: 0.5, max: 4.0, default: 2.0, live: true, description: "cruise" },
        ParamDef { name: "SPD_KP", unit: "N/(m/s)", min: 0.0, max: 50000.0, default: 6500.0, live: true, description: "kp" },
    ];

    #[test]
    fn parses_comments_commas_and_spacing() {
        let text = "# header\n\nSPD_CRUISE       1.500000\n\tspd_kp\t 7100 # Mission Planner\n";
        let e = parse_parm(text, "x.parm").unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!(e[0], ParmEntry { line: 3, name: "SPD_CRUISE".into(), value: 1.5 });
        assert_eq!(e[1].line, 4);
        assert_eq!(e[1].name, "SPD_KP");
        assert_eq!(parse_parm("SPD_KP,7000\n", "mp.parm").unwrap()[0].value, 7000.0, "Mission Planner's comma");
        let mut s = ParamSet::new(T);
        assert_eq!(s.apply_parm_str(text, "x.parm").unwrap(), 2);
        assert_eq!(s.get(1), Some(7100.0));
        // round trip
        let mut s2 = ParamSet::new(T);
        s2.apply_parm_str(&s.to_parm_string(), "round").unwrap();
        assert_eq!(s, s2);
    }

    #[test]
    fn errors_name_the_line_and_leave_the_set_unchanged() {
        let mut s = ParamSet::new(T);
        let cases = [
            ("SPD_CRUISE 1.9\nNO_SUCH 1\n", 2, "unknown parameter NO_SUCH"),
            ("# c\nSPD_KP 10\n\nSPD_CRUISE 9\n", 4, "outside"),
            // twice (case-insensitive): an error at the second line naming the first
            ("# c\nSPD_CRUISE 1.9\nSPD_KP 10\n\nspd_cruise 2.1\n", 5, "SPD_CRUISE is set again (first set on line 2)"),
            ("SPD_CRUISE\n", 1, "expected NAME VALUE"),
            ("SPD_CRUISE abc\n", 1, "not a number"),
            ("SPD_CRUISE nan\n", 1, "not finite"),
            ("SPD_CRUISE 1 2\n", 1, "unexpected"),
            ("A_NAME_LONGER_THAN_16 1\n", 1, "1..=16"),
        ];
        for (text, line, what) in cases {
            let e = s.apply_parm_str(text, "speed.parm").unwrap_err();
            assert_eq!(e.line(), Some(line), "{text:?}: {e}");
            let msg = e.to_string();
            assert!(msg.starts_with(&format!("speed.parm:{line}: ")), "{msg}");
            assert!(msg.contains(what), "{msg}");
            assert_eq!(s.get(0), Some(2.0), "all-or-nothing");
        }
    }
}
