#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! `auvspeed campaign` end to end on a short mission over [`LINK`]: a plan of two
//! strategies and a two-speed frontier × two seeds × two currents, run whole and as three shards that
//! are merged; the merged `runs.csv` must equal the unsharded one byte for byte (the rows depend on
//! simulated time only). Also: an interrupted campaign resumes without redoing finished runs, and a
//! bad plan is refused before anything runs. The tests of campaign data and input bounds
//! (docs/hardening.md: two writers on one folder, hand-edited rows, plans and input files past
//! their bounds, `--jobs`) and those of a frontier outside [u_min, u_max] and of the exit status
//! of an incomplete campaign or merge run the real binary.

use std::path::{Path, PathBuf};

use auv_sitl::sim::DEFAULT_HOME;
use auvspeed::campaign::{self, CampaignArgs};
use clap::Parser;

#[derive(Debug, Parser)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, clap::Subcommand)]
enum Cmd {
    Campaign(CampaignArgs),
}

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// (north, east, depth) after the home item: a surface leg, a shallow dive, a 90° corner, the ascent.
const POINTS: [[f64; 3]; 5] = [[0.0, 0.0, 0.0], [60.0, 0.0, 0.0], [140.0, 0.0, 10.0], [140.0, 80.0, 10.0], [200.0, 80.0, 0.0]];

fn dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write_plan(d: &Path, body: &str) -> PathBuf {
    let mission = d.join("short.waypoints");
    let mut s = String::from("QGC WPL 110\n");
    s.push_str(&format!("0\t1\t0\t16\t0\t0\t0\t0\t{:.8}\t{:.8}\t0.000000\t1\n", DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg));
    for (i, p) in POINTS.iter().enumerate() {
        let (lat, lon) = DEFAULT_HOME.to_lat_lon(p[0], p[1]);
        s.push_str(&format!("{}\t0\t3\t16\t0\t0\t0\t0\t{lat:.8}\t{lon:.8}\t{:.6}\t1\n", i + 1, -p[2]));
    }
    std::fs::write(&mission, s).unwrap();
    let plan = d.join("plan.toml");
    std::fs::write(
        &plan,
        format!(
            "mission = \"{}\"\nparams = \"{ROOT}/params/speed.parm\"\nvehicle = \"{ROOT}/params/vehicles/nps_auv.toml\"\n\
             gains = \"{ROOT}/params/observer_gains.toml\"\ntimeout_s = 1500\n{body}",
            mission.display()
        ),
    )
    .unwrap();
    plan
}

const BODY: &str = "strategies = [\"switching\", \"thrust\"]\nseeds = [1, 2]\n\
                    [current]\nspeeds_mps = [0.0, 0.3]\ndirections_deg = [90]\n\
                    [frontier]\nspeeds_mps = [1.8, 2.4]\n";

/// The transport of the campaigns below.
const LINK: &str = "memory";

fn args(v: &[&str]) -> CampaignArgs {
    let link: &[&str] = if v.first() == Some(&"merge") { &[] } else { &["--link", LINK] };
    let argv = ["auvspeed", "campaign"].into_iter().chain(v.iter().copied()).chain(link.iter().copied());
    let Cmd::Campaign(a) = Cli::try_parse_from(argv).unwrap().cmd;
    a
}

fn csv(d: &Path) -> String {
    std::fs::read_to_string(d.join("runs.csv")).unwrap()
}

#[test]
fn three_shards_merged_equal_the_whole_campaign_row_for_row() {
    let d = dir("campaign-shards");
    let plan = write_plan(&d, BODY);
    let p = plan.display().to_string();
    let whole = d.join("whole");
    let w = whole.display().to_string();
    campaign::main(&args(&[&p, "--quiet", "--no-figures", "--jobs", "2", "--out", &w])).unwrap();
    let text = csv(&whole);
    // 4 configurations × 2 seeds × 2 currents, all finished
    assert_eq!(text.lines().count(), 1 + 16, "{text}");
    assert!(!text.contains(",failed,"), "{text}");
    let summary = std::fs::read_to_string(whole.join("summary.md")).unwrap();
    assert!(summary.contains("Against the frontier at equal mission time"), "{summary}");
    assert!(summary.contains("### switching") && summary.contains("Equivalent constant speed"), "{summary}");
    // the README's units; runs.csv stays SI
    assert!(summary.contains("| Propulsive energy [kJ] |") && !summary.contains("[J]"), "{summary}");
    assert!(summary.contains("| Observer RMS error u [mm/s] |") && summary.contains("| Observer RMS error q [°/s] |"), "{summary}");
    assert!(text.lines().next().unwrap().contains("energy_j"), "{text}");
    let timing = std::fs::read_to_string(whole.join("timing.csv")).unwrap();
    assert_eq!(timing.lines().next(), Some("key,wall_s,sim_s"), "{timing}");
    assert_eq!(timing.lines().count(), 1 + 16, "{timing}");

    let mut shards = Vec::new();
    for k in 1..=3 {
        let s = d.join(format!("shard{k}"));
        campaign::main(&args(&[
            &p,
            "--quiet",
            "--no-figures",
            "--jobs",
            "1",
            "--shard",
            &format!("{k}/3"),
            "--out",
            &s.display().to_string(),
        ]))
        .unwrap();
        assert!(csv(&s).lines().count() > 1);
        shards.push(s.display().to_string());
    }
    let merged = d.join("merged");
    let mut m = vec!["merge"];
    m.extend(shards.iter().map(String::as_str));
    let mo = merged.display().to_string();
    m.extend(["--no-figures", "--out", &mo]);
    campaign::main(&args(&m)).unwrap();
    assert_eq!(csv(&merged), text);

    // resuming a finished campaign runs nothing and keeps every row
    let again = campaign::main(&args(&[&p, "--quiet", "--no-figures", "--out", &w])).unwrap();
    assert!(again.text.starts_with("0 runs"), "{again}");
    assert_eq!(csv(&whole), text);

    // an interrupted campaign: cut the file inside its last row; only that run is done again,
    // and it comes out the same
    // (and a timing.csv of an older version, rows without a header, gets the header in front)
    let cut = &text[..text.len() - 7];
    std::fs::write(whole.join("runs.csv"), cut).unwrap();
    let headless: String = timing.lines().skip(1).map(|l| format!("{l}\n")).collect();
    std::fs::write(whole.join("timing.csv"), &headless).unwrap();
    let resumed = campaign::main(&args(&[&p, "--quiet", "--no-figures", "--out", &w])).unwrap();
    assert!(resumed.text.starts_with("1 runs"), "{resumed}");
    assert_eq!(csv(&whole), text);
    let timing = std::fs::read_to_string(whole.join("timing.csv")).unwrap();
    assert_eq!(timing, format!("key,wall_s,sim_s\n{headless}{}", timing.lines().last().unwrap().to_owned() + "\n"));
}

#[test]
fn a_bad_plan_is_refused_before_anything_runs() {
    let d = dir("campaign-bad");
    let plan = write_plan(&d, &BODY.replace("\"thrust\"", "\"warp\""));
    let out = d.join("out");
    let e = campaign::main(&args(&[&plan.display().to_string(), "--quiet", "--out", &out.display().to_string()])).unwrap_err().to_string();
    assert!(e.contains("strategies") && e.contains("`warp`"), "{e}");
    assert!(!out.exists(), "an output folder was made for a refused plan");
    // a folder of another plan is not resumed into
    let good = write_plan(&d, BODY);
    let o = out.display().to_string();
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("plan.toml"), "mission = \"other\"\n").unwrap();
    let e = campaign::main(&args(&[&good.display().to_string(), "--quiet", "--out", &o])).unwrap_err().to_string();
    assert!(e.contains("another plan"), "{e}");
}

#[test]
fn a_run_that_times_out_is_a_failed_row_and_the_campaign_goes_on() {
    let d = dir("campaign-timeout");
    // 60 s of simulated time cannot fly the 380 m mission: every run times out
    let plan = write_plan(&d, &BODY.replace("seeds = [1, 2]", "seeds = [3]").replace("[frontier]\nspeeds_mps = [1.8, 2.4]\n", ""));
    let text = std::fs::read_to_string(&plan).unwrap().replace("timeout_s = 1500", "timeout_s = 60");
    std::fs::write(&plan, text).unwrap();
    let out = d.join("out");
    let report =
        campaign::main(&args(&[&plan.display().to_string(), "--quiet", "--no-figures", "--out", &out.display().to_string()])).unwrap();
    assert!(report.text.contains("4 of 4 runs") && report.text.contains("4 failed"), "{report}");
    assert!(!report.complete() && report.failed == 4 && report.missing == 0, "{report:?}");
    let rows = csv(&out);
    let failed: Vec<&str> = rows.lines().skip(1).filter(|l| l.contains(",failed,")).collect();
    assert_eq!(failed.len(), rows.lines().count() - 1, "{rows}");
    assert!(failed.iter().all(|l| l.contains("not complete after")), "{rows}");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("## Failed runs") && summary.contains("switching/seed003/c0.00-000"), "{summary}");
}

/// A DVL plan on the short mission: two 15 s dropouts between 30 s and 150 s.
const DVL_BODY: &str = "strategies = [\"switching\"]\nestimators = [\"ts\", \"ts-locked\"]\nseeds = [1]\nestimates_hz = 5\n\
                        [current]\nspeeds_mps = [0.3]\ndirections_deg = [90]\n\
                        [dvl]\ncount = 2\nlength_s = 15.0\nfrom_s = 30.0\nto_s = 150.0\nmin_gap_s = 10.0\nmax_range_m = 300.0\n";

#[test]
fn a_dvl_plan_runs_through_the_engine_and_its_summary_has_the_dropout_rows() {
    let d = dir("campaign-dvl");
    let plan = write_plan(&d, DVL_BODY);
    let out = d.join("out");
    let (p, o) = (plan.display().to_string(), out.display().to_string());
    let report = campaign::main(&args(&[&p, "--quiet", "--no-figures", "--jobs", "1", "--out", &o])).unwrap();
    assert!(report.text.contains("2 of 2 runs") && report.text.contains("0 failed"), "{report}");
    assert!(report.complete(), "{report:?}");
    let text = csv(&out);
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |k: &str| header.iter().position(|h| *h == k).unwrap();
    let rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2, "{text}");
    assert_eq!(rows[0][0], "switching:ts/seed001/c0.30-090");
    assert_eq!(rows[1][0], "switching:ts-locked/seed001/c0.30-090");
    // `ts` lost the DVL for 2 × 15 s, `ts-locked` never: it has no error during dropouts
    let dropout_s: f64 = rows[0][col("dvl_dropout_s")].parse().unwrap();
    assert!((dropout_s - 30.0).abs() <= 0.5, "{dropout_s}");
    assert_eq!(rows[1][col("dvl_dropout_s")], "0");
    let u: f64 = rows[0][col("dropout_rms_u_mps")].parse().unwrap();
    assert!(u.is_finite() && u > 0.0, "{u}");
    assert_eq!(rows[1][col("dropout_rms_u_mps")], "");
    assert!(rows[1][col("locked_rms_u_mps")].parse::<f64>().unwrap() > 0.0);
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    for want in [
        "## DVL dropouts",
        "RMS error during the dropouts:",
        "| `ts` | ",
        "RMS error while locked",
        "| `ts-locked` | ",
        "Table 2 rows with dropouts minus without (each estimator minus `ts-locked`)",
        "| Mission time [s] | ",
    ] {
        assert!(summary.contains(want), "no `{want}` in\n{summary}");
    }
    // it resumes like any campaign: nothing to do, the same rows
    let again = campaign::main(&args(&[&p, "--quiet", "--no-figures", "--out", &o])).unwrap();
    assert!(again.text.starts_with("0 runs"), "{again}");
    assert_eq!(csv(&out), text);
}

#[test]
fn a_bad_dvl_plan_is_refused_before_anything_runs_naming_the_key() {
    let d = dir("campaign-dvl-bad");
    for (bad, key) in [
        (DVL_BODY.replace("length_s = 15.0", "length_s = -15.0"), "`dvl.length_s`"),
        (DVL_BODY.replace("\"ts-locked\"", "\"ts-magic\""), "`estimators`"),
        (DVL_BODY.replace("to_s = 150.0", "to_s = 1600.0"), "`dvl.to_s`"),
    ] {
        let plan = write_plan(&d, &bad);
        let out = d.join("out");
        let e =
            campaign::main(&args(&[&plan.display().to_string(), "--quiet", "--out", &out.display().to_string()])).unwrap_err().to_string();
        assert!(e.contains(key), "{key}: {e}");
        assert!(!out.exists(), "an output folder was made for a refused plan");
    }
}

/// The `auvspeed` binary: this build's, or `AUVSPEED_BIN` (another build's, e.g. to show that these
/// tests fail on one without the fixes).
fn exe() -> String {
    std::env::var("AUVSPEED_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_auvspeed").to_string())
}

/// Runs the `auvspeed` binary with `args` from the repository root: (exit code, stdout, stderr).
fn bin(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(exe()).args(args).current_dir(ROOT).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// Two strategies, one seed, one current: 2 runs.
const TWO: &str = "strategies = [\"switching\", \"thrust\"]\nseeds = [1]\n[current]\nspeeds_mps = [0.3]\ndirections_deg = [90]\n";

#[test]
fn a_second_writer_on_a_folder_is_refused_naming_the_holder_and_a_stale_lock_is_taken() {
    let d = dir("campaign-lock");
    // 4 configurations × 2 seeds × 2 currents on one worker: long enough to be caught running
    let plan = write_plan(&d, BODY);
    let out = d.join("out");
    let (p, o) = (plan.display().to_string(), out.display().to_string());
    let first = std::process::Command::new(exe())
        .args(["campaign", &p, "--quiet", "--no-figures", "--jobs", "1", "--out", &o])
        .current_dir(ROOT)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = first.id().to_string();
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(out.join(campaign::LOCK_FILE)).unwrap_or_default().trim() != pid {
        assert!(t0.elapsed().as_secs() < 30, "the first campaign never took the lock");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let (code, _, err) = bin(&["campaign", &p, "--quiet", "--no-figures", "--jobs", "1", "--out", &o]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains(&o) && err.contains("in use by another campaign") && err.contains(&format!("pid {pid}")), "{err}");
    // a merge into the folder is refused the same way, and so is a merge reading it while it is written
    let m = d.join("merged").display().to_string();
    let (code, _, err) = bin(&["campaign", "merge", &m, "--no-figures", "--out", &o]);
    assert!(code == 1 && err.contains(&format!("pid {pid}")), "{code} {err}");
    let (code, _, err) = bin(&["campaign", "merge", &o, "--no-figures", "--out", &m]);
    assert!(code == 1 && err.contains(&format!("pid {pid}")), "{code} {err}");
    let done = first.wait_with_output().unwrap();
    assert!(done.status.success(), "{}", String::from_utf8_lossy(&done.stderr));
    // every finished run is in runs.csv: the refused writer lost none
    assert_eq!(csv(&out).lines().count(), 1 + 16, "{}", csv(&out));
    // the lock file is left behind, but its lock went with the process: the next writer goes on
    assert!(out.join(campaign::LOCK_FILE).exists());
    let (code, text, err) = bin(&["campaign", &p, "--quiet", "--no-figures", "--out", &o]);
    assert!(code == 0 && text.starts_with("0 runs"), "{code} {text} {err}");
}

#[test]
fn hand_edited_rows_are_refused_naming_the_file_line_and_field() {
    let d = dir("campaign-edited");
    let plan = write_plan(&d, TWO);
    let out = d.join("out");
    let (p, o) = (plan.display().to_string(), out.display().to_string());
    let (code, text, err) = bin(&["campaign", &p, "--quiet", "--no-figures", "--jobs", "2", "--out", &o]);
    assert_eq!(code, 0, "{text} {err}");
    let good = csv(&out);
    let lines: Vec<&str> = good.lines().collect();
    assert_eq!(lines.len(), 3, "{good}");
    let header: Vec<&str> = lines[0].split(',').collect();
    let col = |k: &str| header.iter().position(|h| *h == k).unwrap();
    let edit = |line: &str, k: &str, v: &str| -> String {
        let mut f: Vec<String> = line.split(',').map(String::from).collect();
        f[col(k)] = v.to_string();
        f.join(",")
    };
    let runs = out.join("runs.csv").display().to_string();
    for (bad, want) in [
        // the same row twice: "3 of 2 runs" before
        (format!("{good}{}\n", lines[1]), format!("{runs}:4: run `switching/seed001/c0.30-090` is on line 2 too")),
        // a conflicting duplicate
        (format!("{good}{}\n", edit(lines[1], "mission_time_s", "99999")), format!("{runs}:4:")),
        // fields the key determines
        (good.replace(lines[2], &edit(lines[2], "seed", "9")), format!("{runs}:3: field seed of run `thrust/seed001/c0.30-090` is 9")),
        (good.replace(lines[1], &edit(lines[1], "current_mps", "0.5")), format!("{runs}:2: field current_mps")),
        (good.replace(lines[1], &edit(lines[1], "current_dir_deg", "180")), format!("{runs}:2: field current_dir_deg")),
        // metrics that would drop out of every mean unseen
        (good.replace(lines[1], &edit(lines[1], "energy_j", "inf")), format!("{runs}:2: field energy_j `inf` is not finite")),
        (good.replace(lines[2], &edit(lines[2], "mission_time_s", "NaN")), format!("{runs}:3: field mission_time_s `NaN` is not finite")),
    ] {
        std::fs::write(out.join("runs.csv"), &bad).unwrap();
        let (code, text, err) = bin(&["campaign", &p, "--quiet", "--no-figures", "--out", &o]);
        assert_eq!(code, 1, "{want}: {text} {err}");
        assert!(err.contains(&want), "want `{want}` in {err}");
        // refused before anything ran or was rewritten
        assert_eq!(csv(&out), bad);
        // and merge reads rows the same way
        let m = d.join("merged");
        let (code, _, err) = bin(&["campaign", "merge", &o, "--no-figures", "--out", &m.display().to_string()]);
        assert!(code == 1 && err.contains(&want), "merge, want `{want}` in {err}");
        let _ = std::fs::remove_dir_all(&m);
    }
    std::fs::write(out.join("runs.csv"), &good).unwrap();
    let (code, text, err) = bin(&["campaign", &p, "--quiet", "--no-figures", "--out", &o]);
    assert!(code == 0 && text.starts_with("0 runs") && text.contains("2 of 2 runs"), "{code} {text} {err}");
}

#[test]
fn plans_and_input_files_past_their_bounds_are_refused_before_anything_is_allocated() {
    let d = dir("campaign-bounds");
    let out = d.join("out");
    let o = out.display().to_string();
    // 1e8 seeds: out of memory after ~2.4 GB before; now refused from the counts
    let plan = write_plan(&d, &TWO.replace("seeds = [1]", "seeds = { first = 1, count = 100000000 }"));
    let t0 = std::time::Instant::now();
    let (code, _, err) = bin(&["campaign", &plan.display().to_string(), "--quiet", "--out", &o]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("`seeds`") && err.contains("200000000 runs: at most 1000000"), "{err}");
    assert!(t0.elapsed().as_secs() < 10, "{:?}", t0.elapsed());
    // a plan at the bound is not refused for its size (here: for its frontier, checked later)
    let plan =
        write_plan(&d, &format!("{}[frontier]\nspeeds_mps = [9.0]\n", TWO.replace("seeds = [1]", "seeds = { first = 1, count = 333333 }")));
    let (_, _, err) = bin(&["campaign", &plan.display().to_string(), "--quiet", "--out", &o]);
    assert!(!err.contains("at most 1000000") && err.contains("frontier.speeds_mps"), "{err}");
    assert!(!out.exists());
    // an endless input file: read to 16 MiB and refused, naming the key and the file
    let text = std::fs::read_to_string(write_plan(&d, TWO)).unwrap();
    for key in ["params", "vehicle", "gains", "mission"] {
        let mut lines: Vec<String> = text.lines().filter(|l| !l.starts_with(&format!("{key} ="))).map(String::from).collect();
        lines.insert(0, format!("{key} = \"/dev/zero\""));
        let plan = d.join(format!("zero-{key}.toml"));
        std::fs::write(&plan, lines.join("\n") + "\n").unwrap();
        let (code, _, err) = bin(&["campaign", &plan.display().to_string(), "--quiet", "--out", &o]);
        assert_eq!(code, 1, "{key}: {err}");
        assert!(err.contains(&format!("`{key}`")) && err.contains("/dev/zero") && err.contains("larger than 16 MiB"), "{key}: {err}");
        assert!(!err.contains("no such file"), "{key}: {err}");
    }
    // --jobs 100000 started 100000 workers
    let plan = write_plan(&d, TWO).display().to_string();
    let (code, _, err) = bin(&["campaign", &plan, "--quiet", "--jobs", "100000", "--out", &o]);
    assert!(code == 1 && err.contains("--jobs 100000: at most"), "{err}");
    assert!(!out.exists());
}

#[test]
fn a_frontier_outside_u_min_u_max_is_refused_and_incomplete_campaigns_exit_non_zero() {
    let d = dir("campaign-exit");
    let out = d.join("out");
    let o = out.display().to_string();
    // SPD_U_MAX is 2.5 m/s: each run at 2.6 would fail, and the campaign exit 0
    let plan = write_plan(&d, &format!("{TWO}[frontier]\nspeeds_mps = [1.8, 2.6]\n"));
    let (code, _, err) = bin(&["campaign", &plan.display().to_string(), "--quiet", "--out", &o]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("`frontier.speeds_mps`") && err.contains("SPD_CRUISE = 2.6") && err.contains("SPD_U_MAX = 2.5"), "{err}");
    assert!(!out.exists());
    // failed runs (60 s cannot fly the mission): the folder is written, the exit status is 2
    let plan = write_plan(&d, TWO);
    let text = std::fs::read_to_string(&plan).unwrap().replace("timeout_s = 1500", "timeout_s = 60");
    std::fs::write(&plan, text).unwrap();
    let p = plan.display().to_string();
    let (code, text, err) = bin(&["campaign", &p, "--quiet", "--no-figures", "--out", &o]);
    assert_eq!(code, 2, "{text} {err}");
    assert!(
        text.contains("2 of 2 runs") && text.contains("2 failed") && err.contains("incomplete: 2 runs failed, 0 missing"),
        "{text} {err}"
    );
    // a merge of 1 of 2 shards: 1 missing, exit 2
    let s1 = d.join("s1").display().to_string();
    let (code, _, err) = bin(&["campaign", &p, "--quiet", "--no-figures", "--shard", "1/2", "--out", &s1]);
    assert_eq!(code, 2, "{err}");
    let m = d.join("m").display().to_string();
    let (code, text, err) = bin(&["campaign", "merge", &s1, "--no-figures", "--out", &m]);
    assert_eq!(code, 2, "{text} {err}");
    assert!(text.contains("1 of 2 runs merged") && text.contains("1 missing") && err.contains("1 missing"), "{text} {err}");
}
