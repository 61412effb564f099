//! The declarative parameter table (ArduPilot style: one named, documented, bounded value per
//! tunable) and the current values over it.
//!
//! A program writes its table once as a `static` slice of [`ParamDef`]; [`ParamSet`] holds the
//! values in table order, which is also `PARAM_VALUE.param_index`, so the order must not change
//! while a ground station is connected (mavlink.io parameter protocol: the set is fixed after the
//! first read). The API mirrors `auv-sitl`'s `autopilot::params::ParamSet` (`len`, `is_empty`,
//! `def`, `index_of`, `get`, `set`) so the vehicle can move onto this crate without changing its
//! call sites; the only difference is that the table is passed to [`ParamSet::new`].

use std::fmt;

/// Writes a program's parameter table once and generates from it both the static `TABLE` of
/// [`ParamDef`]s (what PARAM_VALUE, `.parm` loading, the defaults, the range checks and the docs use)
/// and a typed index enum `P` (`P::X as usize` is the param_index), so a parameter cannot be added to
/// one and forgotten in the other. Each row:
///
/// ```text
/// IDENT: "NAME", "unit", min, max, default, live|start, "description";
/// ```
///
/// `live`: a PARAM_SET takes effect at once; `start`: it is stored (and echoed) but read only when
/// the program next starts ([`ParamDef::live`]).
#[macro_export]
macro_rules! param_table {
    ($( $id:ident : $name:literal, $unit:literal, $min:expr, $max:expr, $default:expr, $when:ident, $desc:literal; )*) => {
        /// Typed index into [`TABLE`]; `P::X as usize` is the param_index.
        #[allow(non_camel_case_types)]
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        #[repr(usize)]
        pub enum P { $( $id, )* }

        impl From<P> for usize {
            fn from(p: P) -> usize {
                p as usize
            }
        }

        impl P {
            /// This parameter's row of [`TABLE`].
            pub fn def(self) -> &'static $crate::ParamDef {
                &TABLE[self as usize]
            }
        }

        /// The parameter table, in PARAM_VALUE.param_index order.
        pub static TABLE: &[$crate::ParamDef] = &[
            $( $crate::ParamDef {
                name: $name,
                unit: $unit,
                min: $min,
                max: $max,
                default: $default,
                live: $crate::__param_live!($when),
                description: $desc,
            }, )*
        ];
    };
}

/// The `live` / `start` column of [`param_table!`] (anything else does not compile).
#[doc(hidden)]
#[macro_export]
macro_rules! __param_live {
    (live) => {
        true
    };
    (start) => {
        false
    };
}

/// One tunable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamDef {
    /// ≤ 16 characters, upper case, digits and `_` (MAVLink param_id).
    pub name: &'static str,
    pub unit: &'static str,
    pub min: f32,
    pub max: f32,
    pub default: f32,
    /// A PARAM_SET takes effect at once (`true`), or only at the next start (`false`: the value is
    /// stored and echoed, the running program keeps what it read at start-up).
    pub live: bool,
    pub description: &'static str,
}

impl ParamDef {
    /// What [`ParamDef::live`] means, for docs and logs: "at once" or "next start".
    pub fn applies(&self) -> &'static str {
        if self.live { "at once" } else { "next start" }
    }
    /// Whether the value must be a whole number: unit `enum` or `bool` (checked by
    /// [`ParamSet::set_index`], so by PARAM_SET and the `.parm` loader alike).
    pub fn is_integral(&self) -> bool {
        matches!(self.unit, "enum" | "bool")
    }
}

impl fmt::Display for ParamDef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} = {} {} [{}, {}]: {}", self.name, self.default, self.unit, self.min, self.max, self.description)
    }
}

/// Why a value was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("unknown parameter {0}")]
    Unknown(String),
    #[error("{name} = {value} is outside [{min}, {max}]")]
    OutOfRange { name: &'static str, value: f32, min: f32, max: f32 },
    #[error("{name} = {value}: an {unit} takes whole numbers only")]
    NotAnInteger { name: &'static str, value: f32, unit: &'static str },
}

/// Checks a table once (tests and start-up): names ≤ 16 chars of `A-Z0-9_`, unique, finite
/// bounds with min ≤ default ≤ max, unit and description present.
pub fn validate_table(table: &[ParamDef]) -> Result<(), String> {
    for (i, d) in table.iter().enumerate() {
        if d.name.is_empty() || d.name.len() > 16 {
            return Err(format!("{}: name must be 1..=16 characters", d.name));
        }
        if !d.name.chars().all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_') {
            return Err(format!("{}: name must be upper case ASCII, digits and _", d.name));
        }
        if !(d.min.is_finite() && d.max.is_finite() && d.min <= d.default && d.default <= d.max) {
            return Err(format!("{d}: bounds must be finite with min <= default <= max"));
        }
        if d.unit.is_empty() || d.description.is_empty() {
            return Err(format!("{}: unit and description are required", d.name));
        }
        if table[..i].iter().any(|o| o.name == d.name) {
            return Err(format!("{}: duplicate name", d.name));
        }
    }
    Ok(())
}

/// A table and its current values; the order is fixed (PARAM_VALUE.param_index).
#[derive(Debug, Clone, PartialEq)]
pub struct ParamSet {
    table: &'static [ParamDef],
    values: Vec<f32>,
}

impl ParamSet {
    /// All parameters at their defaults.
    pub fn new(table: &'static [ParamDef]) -> Self {
        Self { table, values: table.iter().map(|d| d.default).collect() }
    }
    pub fn table(&self) -> &'static [ParamDef] {
        self.table
    }
    pub fn len(&self) -> usize {
        self.values.len()
    }
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }
    pub fn def(&self, index: usize) -> Option<&'static ParamDef> {
        self.table.get(index)
    }
    /// Index of `name`; MAVLink param_ids are upper case, but a ground station typing lower case is
    /// forgiven. Trailing NULs (a 16-byte param_id) are ignored.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        let name = name.trim_end_matches('\0');
        self.table.iter().position(|d| d.name.eq_ignore_ascii_case(name))
    }
    pub fn get(&self, index: usize) -> Option<f32> {
        self.values.get(index).copied()
    }
    /// The value of `name`, if it exists.
    pub fn get_by_name(&self, name: &str) -> Option<f32> {
        self.index_of(name).and_then(|i| self.get(i))
    }
    /// The value at `index` widened to f64 for the control loops (NaN for an index out of the
    /// table, which a typed index of the owning program cannot produce).
    pub fn value(&self, index: impl Into<usize>) -> f64 {
        self.values.get(index.into()).map_or(f64::NAN, |v| f64::from(*v))
    }
    /// Set by name; out-of-range or non-finite values are refused and the old value kept. Returns the
    /// value now in force.
    pub fn set(&mut self, name: &str, value: f32) -> Result<f32, ParamError> {
        let i = self.index_of(name).ok_or_else(|| ParamError::Unknown(name.trim_end_matches('\0').to_string()))?;
        self.set_index(i, value)
    }
    /// Set by index (same checks as [`ParamSet::set`]).
    pub fn set_index(&mut self, index: usize, value: f32) -> Result<f32, ParamError> {
        let d = self.table.get(index).ok_or_else(|| ParamError::Unknown(format!("#{index}")))?;
        // NaN fails both comparisons, so `!(..)` catches it with the infinities.
        if !(value >= d.min && value <= d.max) {
            return Err(ParamError::OutOfRange { name: d.name, value, min: d.min, max: d.max });
        }
        // an enum or a bool is one of its values: 0.5 of SPD_VEL_SRC would be read as 1
        if d.is_integral() && value.fract() != 0.0 {
            return Err(ParamError::NotAnInteger { name: d.name, value, unit: d.unit });
        }
        self.values[index] = value;
        Ok(value)
    }
    /// (definition, value) in table order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static ParamDef, f32)> + '_ {
        self.table.iter().zip(self.values.iter().copied())
    }
}

/// The table as a Markdown table (name, unit, range, default, when a PARAM_SET applies,
/// description): what docs/parameters.md shows, generated rather than typed twice.
pub fn markdown_table(table: &[ParamDef]) -> String {
    let mut s = String::from("| name | unit | range | default | applies | description |\n|---|---|---|---|---|---|\n");
    for d in table {
        s.push_str(&format!(
            "| `{}` | {} | {} … {} | {} | {} | {} |\n",
            d.name,
            d.unit,
            d.min,
            d.max,
            d.default,
            d.applies(),
            d.description.replace('|', "\\|")
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    static T: &[ParamDef] = &[
        ParamDef { name: "SPD_CRUISE", unit: "m/s", min: 0.5, max: 4.0, default: 2.0, live: true, description: "cruise" },
        ParamDef { name: "A_SIXTEEN_CHARS_", unit: "1", min: -1.0, max: 1.0, default: 0.0, live: false, description: "16 chars" },
    ];

    #[test]
    fn table_and_api() {
        validate_table(T).unwrap();
        let mut s = ParamSet::new(T);
        assert_eq!(s.len(), 2);
        assert!(!s.is_empty());
        assert_eq!(s.index_of("spd_cruise\0\0"), Some(0));
        assert_eq!(s.get(0), Some(2.0));
        assert_eq!(s.set("SPD_CRUISE", 2.5), Ok(2.5));
        for bad in [f32::NAN, f32::INFINITY, 4.01, 0.0] {
            assert!(matches!(s.set("SPD_CRUISE", bad), Err(ParamError::OutOfRange { name: "SPD_CRUISE", .. })));
        }
        assert_eq!(s.value(0usize), 2.5);
        assert_eq!(s.set("NOPE", 1.0), Err(ParamError::Unknown("NOPE".into())));
        assert_eq!(s.def(2), None);
        assert!(s.value(9usize).is_nan());
    }

    /// An enum such as `SPD_VEL_SRC` must not take 0.5.
    #[test]
    fn enums_and_bools_take_whole_numbers_only() {
        static E: &[ParamDef] = &[
            ParamDef { name: "SRC", unit: "enum", min: 0.0, max: 2.0, default: 0.0, live: false, description: "source" },
            ParamDef { name: "ON", unit: "bool", min: 0.0, max: 1.0, default: 0.0, live: true, description: "switch" },
        ];
        let mut s = ParamSet::new(E);
        for (name, bad) in [("SRC", 0.5), ("SRC", 1.999), ("ON", 0.25), ("ON", 1e-7)] {
            assert!(matches!(s.set(name, bad), Err(ParamError::NotAnInteger { .. })), "{name} = {bad}");
        }
        assert_eq!((s.get(0), s.get(1)), (Some(0.0), Some(0.0)), "nothing set");
        let e = s.set("SRC", 0.5).unwrap_err().to_string();
        assert_eq!(e, "SRC = 0.5: an enum takes whole numbers only");
        assert_eq!((s.set("SRC", 2.0), s.set("ON", 1.0)), (Ok(2.0), Ok(1.0)));
        assert!(s.def(0).is_some_and(ParamDef::is_integral) && !T[0].is_integral());
    }

    mod generated {
        crate::param_table! {
            FIRST_ROW:  "FIRST",  "m/s", 0.5, 4.0, 2.0, live,  "applies at once";
            SECOND_ROW: "SECOND", "1",   0.0, 1.0, 1.0, start, "applies at the next start";
        }
    }

    #[test]
    fn param_table_generates_the_index_the_rows_and_the_live_column() {
        use generated::{P, TABLE};
        validate_table(TABLE).unwrap();
        assert_eq!(TABLE.len(), 2);
        assert_eq!((P::SECOND_ROW as usize, usize::from(P::FIRST_ROW)), (1, 0));
        assert_eq!(P::SECOND_ROW.def().name, "SECOND");
        assert_eq!((P::FIRST_ROW.def().live, P::SECOND_ROW.def().live), (true, false));
        assert_eq!((P::FIRST_ROW.def().applies(), P::SECOND_ROW.def().applies()), ("at once", "next start"));
        assert_eq!(ParamSet::new(TABLE).value(P::FIRST_ROW), 2.0);
        let md = markdown_table(TABLE);
        assert!(md.starts_with("| name | unit | range | default | applies | description |\n"), "{md}");
        assert!(md.contains("| `SECOND` | 1 | 0 … 1 | 1 | next start | applies at the next start |\n"), "{md}");
    }

    #[test]
    fn validate_rejects_bad_tables() {
        static LONG: &[ParamDef] =
            &[ParamDef { name: "SEVENTEEN_CHARS_X", unit: "1", min: 0.0, max: 1.0, default: 0.0, live: true, description: "x" }];
        static LOWER: &[ParamDef] =
            &[ParamDef { name: "lower", unit: "1", min: 0.0, max: 1.0, default: 0.0, live: true, description: "x" }];
        static DEF: &[ParamDef] = &[ParamDef { name: "X", unit: "1", min: 0.0, max: 1.0, default: 2.0, live: true, description: "x" }];
        assert!(validate_table(LONG).is_err());
        assert!(validate_table(LOWER).is_err());
        assert!(validate_table(DEF).is_err());
    }
}
