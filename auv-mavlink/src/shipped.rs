//! The files a program ships with (`params/…`: vehicle, gains, parameters, the default mission),
//! found when the program is not run from the repository root.
//!
//! A default path such as `params/vehicles/nps_auv.toml` is taken relative to the working directory
//! first (what the programs always did), then relative to the source tree the binary was built from
//! (the caller passes it, `env!("CARGO_MANIFEST_DIR")`). Only defaults fall back: a path the user
//! typed is taken as typed. When the file is in neither place the default path is kept (a command
//! that never reads it still runs) and [`Shipped::Missing`] carries the hint the program prints if
//! the error it ends with names that file.
//!
//! [`report_error`] is that printing, for both programs: the error, then the hint of each missing
//! default the error names.

use std::path::{Path, PathBuf};

/// Where a shipped default was found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Shipped {
    /// Relative to the working directory, or in the source tree: use this path.
    Found(PathBuf),
    /// In neither place: the path is the default as written, `hint` says what to do.
    Missing { path: PathBuf, hint: String },
}

impl Shipped {
    /// The path to use (found or, when missing, the default as written).
    pub fn path(&self) -> &Path {
        match self {
            Self::Found(p) | Self::Missing { path: p, .. } => p,
        }
    }

    /// The hint when the file was not found.
    pub fn hint(&self) -> Option<&str> {
        match self {
            Self::Found(_) => None,
            Self::Missing { hint, .. } => Some(hint),
        }
    }
}

/// Looks `default` (a relative path such as `params/speed.parm`) up in the working directory, then
/// under `source_root`. `option` is the command-line option (or plan key) that overrides it, for
/// the hint.
pub fn resolve(default: &Path, source_root: &Path, option: &str) -> Shipped {
    if default.is_absolute() || default.exists() {
        return Shipped::Found(default.to_path_buf());
    }
    let in_tree = source_root.join(default);
    if in_tree.exists() {
        return Shipped::Found(in_tree);
    }
    let cwd = std::env::current_dir().map(|d| d.display().to_string()).unwrap_or_else(|_| "the working directory".into());
    Shipped::Missing {
        path: default.to_path_buf(),
        hint: format!(
            "{} (the default of {option}) is neither under {cwd} nor under the source tree {}: run from the repository root or pass {option} PATH",
            default.display(),
            source_root.display()
        ),
    }
}

/// `prefix: error`, then a `  hint: …` line for every hint (of [`resolve`]) whose path the error
/// names: a missing default the error is not about stays quiet. One line per entry, each ending in
/// a newline.
pub fn error_report(prefix: &str, error: &dyn std::fmt::Display, hints: &[String]) -> String {
    let text = error.to_string();
    let mut out = format!("{prefix}: {text}\n");
    for h in hints {
        if h.split(' ').next().is_some_and(|path| text.contains(path)) {
            out.push_str("  hint: ");
            out.push_str(h);
            out.push('\n');
        }
    }
    out
}

/// Prints [`error_report`] on stderr: how `auvspeed` and `auv-sitl` end on an error.
pub fn report_error(prefix: &str, error: &dyn std::fmt::Display, hints: &[String]) {
    eprint!("{}", error_report(prefix, error, hints));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_in_the_source_tree_and_names_the_option_when_missing() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let s = resolve(Path::new("Cargo.toml"), Path::new("/nonexistent"), "--x");
        assert!(matches!(s, Shipped::Found(_)), "{s:?}");
        // the tests run in the crate's folder: `shipped.rs` only exists under `src/`
        let s = resolve(Path::new("shipped.rs"), &root.join("src"), "--x");
        assert_eq!(s.path(), root.join("src/shipped.rs"));
        let s = resolve(Path::new("params/none.toml"), root, "--vehicle");
        assert_eq!(s.path(), Path::new("params/none.toml"));
        let hint = s.hint().unwrap_or_default();
        assert!(hint.contains("--vehicle PATH") && hint.contains("params/none.toml"), "{hint}");
    }

    #[test]
    fn an_error_gets_the_hints_of_the_missing_defaults_it_names_only() {
        let hints = vec![
            "params/vehicles/nps_auv.toml (the default of --vehicle) is neither under /x nor under the source tree /y: run from the repository root or pass --vehicle PATH".to_owned(),
            "params/observer_gains.toml (the default of --gains) is neither under /x nor under the source tree /y: run from the repository root or pass --gains PATH".to_owned(),
        ];
        let e = "observer: params/vehicles/nps_auv.toml: No such file or directory";
        let r = error_report("auvspeed run", &e, &hints);
        assert_eq!(r, format!("auvspeed run: {e}\n  hint: {}\n", hints[0]));
        assert_eq!(error_report("auv-sitl", &"bad link", &hints), "auv-sitl: bad link\n");
        assert_eq!(error_report("auv-sitl", &"bad link", &[]), "auv-sitl: bad link\n");
    }
}
