//! MAVLink 2 signing keys as both programs read them (`--signing-key FILE`): 64 hex digits
//! (whitespace ignored, so a trailing newline is fine) or exactly 32 raw bytes.

use std::path::Path;

/// Parses a key file's contents: 64 hex digits (whitespace ignored) or exactly 32 raw bytes.
pub fn parse_signing_key(bytes: &[u8]) -> Result<[u8; 32], String> {
    let text: String = String::from_utf8_lossy(bytes).chars().filter(|c| !c.is_whitespace()).collect();
    let mut key = [0u8; 32];
    if text.len() == 64 && text.chars().all(|c| c.is_ascii_hexdigit()) {
        for (i, k) in key.iter_mut().enumerate() {
            *k = u8::from_str_radix(&text[2 * i..2 * i + 2], 16).map_err(|e| e.to_string())?;
        }
        Ok(key)
    } else if bytes.len() == 32 {
        key.copy_from_slice(bytes);
        Ok(key)
    } else {
        Err(format!("expected 64 hex digits or 32 raw bytes, got {} bytes", bytes.len()))
    }
}

/// Reads and parses a key file; the error is the reason only (callers add the path).
pub fn read_signing_key(path: &Path) -> Result<[u8; 32], String> {
    let bytes = crate::input::read_capped(path).map_err(|e| e.to_string())?;
    parse_signing_key(&bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_or_raw() {
        assert_eq!(parse_signing_key(format!("{}\n", "0a".repeat(32)).as_bytes()), Ok([10u8; 32]));
        assert_eq!(parse_signing_key(&[7u8; 32]), Ok([7u8; 32]));
        assert!(parse_signing_key(b"abc").unwrap_err().contains("64 hex digits"));
    }
}
