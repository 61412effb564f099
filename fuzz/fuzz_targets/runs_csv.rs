//! `runs.csv` rows (`auvspeed::campaign::rows::Row::parse`): a campaign resumes and merges from
//! these files, and users edit them. The first byte picks the columns (bit 0: a `[dvl]` plan's);
//! the rest is the text, line by line. Invariants: no panic; a row that parses writes back
//! (`to_line`) to a line that parses to the same row, bit for bit, whenever its free-text fields
//! hold no comma, quote or line break (the engine writes none; `to_line` replaces them in the
//! reason); every metric it gives is finite.
#![no_main]

use auvspeed::campaign::rows::Row;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&opts, text)) = data.split_first() else { return };
    let dvl = opts & 1 != 0;
    let Ok(text) = std::str::from_utf8(text) else { return };
    for line in text.lines() {
        let Ok(row) = Row::parse(line, dvl) else { continue };
        assert!(row.values.iter().flatten().all(|v| v.is_finite()), "{line}");
        let plain = |s: &str| !s.contains([',', '"', '\n', '\r']);
        if plain(&row.key) && plain(&row.config) && plain(&row.strategy) && plain(&row.reason) {
            let back = Row::parse(&row.to_line(), dvl).unwrap_or_else(|e| panic!("{line}: written back, refused: {e}"));
            assert_eq!(back, row, "{line}");
        }
    }
});
