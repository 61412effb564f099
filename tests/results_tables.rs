#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! The per-group results tables of README.md and docs/results.md are generated from the campaign
//! summaries kept in `docs/results/` (copies of `out/campaign/table2/summary.md` and
//! `out/campaign/currents/summary.md`), never typed by hand: this test fails when they drift and
//! says how to regenerate them.
//!
//! ```sh
//! cargo run --release -- campaign params/campaigns/table2.toml && cp out/campaign/table2/summary.md docs/results/table2-summary.md
//! cargo run --release -- campaign params/campaigns/currents.toml && cp out/campaign/currents/summary.md docs/results/currents-summary.md
//! UPDATE_DOCS=1 cargo test --release --test results_tables
//! ```

use std::collections::BTreeMap;
use std::path::Path;

const HOW: &str = "UPDATE_DOCS=1 cargo test --release --test results_tables";

/// One strategy's "in each current group" table of a summary: metric → (group → cell).
struct Groups {
    groups: Vec<String>,
    cells: BTreeMap<String, Vec<String>>,
}

fn groups_of(summary: &str, strategy: &str) -> Groups {
    let heading = format!("#### {strategy}, in each current group");
    let at = summary.find(&heading).unwrap_or_else(|| panic!("no `{heading}` in the summary"));
    // the table right after the heading: its rows up to the first line that is not one
    let mut rows = summary[at..].lines().skip_while(|l| !l.starts_with('|')).take_while(|l| l.starts_with('|'));
    let header: Vec<String> = cells(rows.next().expect("a header row"));
    // | metric | group … | in every group | worst group |
    let groups: Vec<String> = header[1..].iter().take_while(|g| *g != "in every group").cloned().collect();
    let mut out = BTreeMap::new();
    for row in rows.skip(1) {
        let c = cells(row);
        out.insert(c[0].clone(), c[1..=groups.len()].to_vec());
    }
    Groups { groups, cells: out }
}

fn cells(row: &str) -> Vec<String> {
    row.trim().trim_matches('|').split('|').map(|c| c.trim().to_string()).collect()
}

/// `-7.600 ± 0.03840 ✓` → (−7.6, 0.0384).
fn value(cell: &str) -> (f64, f64) {
    let mut it = cell.split('±').map(|s| s.trim().trim_end_matches(['✓', '✗']).trim());
    let m: f64 = it.next().and_then(|s| s.parse().ok()).unwrap_or_else(|| panic!("not a number: `{cell}`"));
    let h: f64 = it.next().and_then(|s| s.parse().ok()).unwrap_or(0.0);
    (m, h)
}

/// The metric row whose name starts with `prefix`, with its unit scale to the table's unit.
fn row<'a>(g: &'a Groups, prefix: &str) -> (&'a Vec<String>, f64) {
    let (name, v) = g.cells.iter().find(|(k, _)| k.starts_with(prefix)).unwrap_or_else(|| panic!("no row `{prefix}…`"));
    let scale = if name.ends_with("[J]") { 1e-3 } else { 1.0 };
    (v, scale)
}

fn fmt(cell: &str, scale: f64, digits: usize) -> String {
    let (m, h) = value(cell);
    format!("{:+.*} ± {:.*}", digits, m * scale, digits, h * scale).replace("+-", "-")
}

fn switches(cell: &str) -> String {
    let (m, _) = value(cell);
    let s = format!("{m:.2}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// The table: one line per current group of table2 then of currents; with `switching` columns
/// for docs/results.md.
fn table(with_switching: bool) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/results");
    let mut lines = vec![if with_switching {
        "| current | max heel [°] | RMS heel [°] | turn overshoot x [m] | turn overshoot y [m] | energy [kJ] | switches | `switching` max heel [°] | `switching` switches |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|".to_string()
    } else {
        "| current | max heel [°] | RMS heel [°] | turn overshoot x [m] | turn overshoot y [m] | energy [kJ] | switches a mission |\n|---|---:|---:|---:|---:|---:|---:|".to_string()
    }];
    let mut seen = Vec::new();
    for file in ["table2-summary.md", "currents-summary.md"] {
        let summary = std::fs::read_to_string(root.join(file)).unwrap_or_else(|e| panic!("docs/results/{file}: {e}"));
        let p = groups_of(&summary, "switching-preview");
        let s = groups_of(&summary, "switching");
        for (i, group) in p.groups.iter().enumerate() {
            if seen.contains(group) {
                continue;
            }
            seen.push(group.clone());
            let cell = |g: &Groups, prefix: &str, digits: usize| {
                let (v, scale) = row(g, prefix);
                fmt(&v[i], scale, digits)
            };
            let mut line = format!(
                "| {group} | {} | {} | {} | {} | {} | {} |",
                cell(&p, "Max heel", 2),
                cell(&p, "RMS heel", 2),
                cell(&p, "Max turn overshoot along x", 2),
                cell(&p, "Max turn overshoot along y", 2),
                cell(&p, "Propulsive energy", 0),
                switches(&row(&p, "Strategy switches").0[i]),
            );
            if with_switching {
                let j = s.groups.iter().position(|g| g == group).expect("the same groups for both strategies");
                let (v, _) = row(&s, "Max heel");
                line += &format!(" {} | {} |", fmt(&v[j], 1.0, 2), switches(&row(&s, "Strategy switches").0[j]));
            }
            lines.push(line);
        }
    }
    lines.join("\n") + "\n"
}

fn check(file: &str, with_switching: bool) {
    let begin = format!("<!-- results-table:begin (generated by tests/results_tables.rs; {HOW}) -->\n");
    let end = "<!-- results-table:end -->";
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
    let doc = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{file}: {e}"));
    let (Some(a), Some(b)) = (doc.find("<!-- results-table:begin"), doc.find(end)) else {
        panic!("{file} has no `<!-- results-table:begin … -->` / `{end}` markers");
    };
    let want = format!("{begin}{}", table(with_switching));
    if doc[a..b] == want {
        return;
    }
    if std::env::var_os("UPDATE_DOCS").is_some() {
        std::fs::write(&path, format!("{}{}{}", &doc[..a], want, &doc[b..])).expect("write");
        return;
    }
    panic!("{file}'s results table differs from docs/results/*-summary.md; regenerate with\n  {HOW}");
}

#[test]
fn the_readme_results_table_is_generated_from_the_campaign_summaries() {
    check("README.md", false);
}

#[test]
fn the_results_page_table_is_generated_from_the_campaign_summaries() {
    check("docs/results.md", true);
}

#[test]
fn a_summary_cell_reads_back() {
    assert_eq!(value("-7.600 ± 0.03840 ✓"), (-7.6, 0.0384));
    assert_eq!(fmt("76198 ± 792.7 ✗", 1e-3, 0), "+76 ± 1");
    assert_eq!(fmt("-0.001 ± 0.02", 1.0, 2), "-0.00 ± 0.02");
    assert_eq!(switches("6.000 ± 0"), "6");
    assert_eq!(switches("8.850 ± 0.5"), "8.85");
}
