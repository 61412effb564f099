//! Schema of the vehicle coefficient file (`params/vehicles/*.toml`). (Skeleton; the plant work
//! fills in the schema and keeps `VehicleFile::load`.)

use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum VehicleFileError {
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
}

#[derive(Debug, Clone, Default)]
pub struct VehicleFile {}

impl VehicleFile {
    pub fn load(_path: &Path) -> Result<Self, VehicleFileError> {
        Ok(VehicleFile {})
    }
}
