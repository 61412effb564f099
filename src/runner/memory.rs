//! [`super::Transport::Memory`]: not wired yet.

use super::{Prepared, RawRun, RunError, RunSpec};

pub(super) fn run(spec: &RunSpec, _prep: &Prepared, _progress: &dyn Fn(f64)) -> Result<RawRun, RunError> {
    Err(RunError::Config(format!("{}: transport: the memory link is not implemented yet (use udp)", spec.name)))
}
