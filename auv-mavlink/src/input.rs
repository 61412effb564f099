//! Reading an input file (a `.parm`, a mission, a gains or signing-key file) with a bound on its
//! size: a path such as `/dev/zero` or a multi-gigabyte file given by mistake is refused after
//! [`MAX_INPUT_BYTES`] instead of being read until the process runs out of memory.

use std::io::{Error, ErrorKind, Read};
use std::path::Path;

/// The largest input file read, 16 MiB (the shipped ones are at most a few kB; a 20 000-item mission
/// in QGC WPL is ~1.3 MB).
pub const MAX_INPUT_BYTES: u64 = 16 << 20;

/// The bytes of `path`, at most [`MAX_INPUT_BYTES`] (more: an error of kind
/// [`ErrorKind::FileTooLarge`] saying so; the caller names the file).
pub fn read_capped(path: &Path) -> std::io::Result<Vec<u8>> {
    let f = std::fs::File::open(path)?;
    let mut buf = Vec::new();
    f.take(MAX_INPUT_BYTES + 1).read_to_end(&mut buf)?;
    if buf.len() as u64 > MAX_INPUT_BYTES {
        return Err(Error::new(ErrorKind::FileTooLarge, format!("larger than {} MiB, the bound on an input file", MAX_INPUT_BYTES >> 20)));
    }
    Ok(buf)
}

/// [`read_capped`] as UTF-8 text.
pub fn read_capped_string(path: &Path) -> std::io::Result<String> {
    String::from_utf8(read_capped(path)?)
        .map_err(|e| Error::new(ErrorKind::InvalidData, format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_endless_file_is_refused_at_the_bound() {
        let e = read_capped_string(Path::new("/dev/zero")).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::FileTooLarge);
        assert!(e.to_string().contains("16 MiB"), "{e}");
        assert_eq!(read_capped_string(Path::new("/nonexistent/x")).unwrap_err().kind(), ErrorKind::NotFound);
    }
}
