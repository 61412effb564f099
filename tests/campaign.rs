#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a failed unwrap is a failed test
//! `auvspeed campaign` end to end on a short mission over [`LINK`]: a plan of two
//! strategies and a two-speed frontier × two seeds × two currents, run whole and as three shards that
//! are merged; the merged `runs.csv` must equal the unsharded one byte for byte (the rows depend on
//! simulated time only). Also: an interrupted campaign resumes without redoing finished runs, and a
//! bad plan is refused before anything runs.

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
    assert!(again.starts_with("0 runs"), "{again}");
    assert_eq!(csv(&whole), text);

    // an interrupted campaign: cut the file inside its last row; only that run is done again,
    // and it comes out the same
    let cut = &text[..text.len() - 7];
    std::fs::write(whole.join("runs.csv"), cut).unwrap();
    let resumed = campaign::main(&args(&[&p, "--quiet", "--no-figures", "--out", &w])).unwrap();
    assert!(resumed.starts_with("1 runs"), "{resumed}");
    assert_eq!(csv(&whole), text);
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
    assert!(report.contains("4 of 4 runs") && report.contains("4 failed"), "{report}");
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
    assert!(report.contains("2 of 2 runs") && report.contains("0 failed"), "{report}");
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
    assert!(again.starts_with("0 runs"), "{again}");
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
