//! The autopilot's one declarative parameter table (ArduPilot style: one named, documented, bounded
//! value per tunable). (API skeleton.)

/// One tunable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamDef {
    /// ≤ 16 characters, upper case (MAVLink param_id).
    pub name: &'static str,
    pub unit: &'static str,
    pub min: f32,
    pub max: f32,
    pub default: f32,
    pub description: &'static str,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("unknown parameter {0}")]
    Unknown(String),
    #[error("{name} = {value} is outside [{min}, {max}]")]
    OutOfRange { name: &'static str, value: f32, min: f32, max: f32 },
}

/// The table and its current values; the order is fixed (PARAM_VALUE.param_index).
#[derive(Debug, Clone)]
pub struct ParamSet {}

impl ParamSet {
    pub fn len(&self) -> usize {
        0
    }
    pub fn is_empty(&self) -> bool {
        true
    }
    pub fn def(&self, _index: usize) -> Option<&'static ParamDef> {
        None
    }
    pub fn index_of(&self, _name: &str) -> Option<usize> {
        None
    }
    pub fn get(&self, _index: usize) -> Option<f32> {
        None
    }
    /// Set by name; out-of-range or non-finite values are refused and the old value kept.
    pub fn set(&mut self, name: &str, _value: f32) -> Result<f32, ParamError> {
        Err(ParamError::Unknown(name.to_string()))
    }
}
