//! `pickcell sim`'s report: report.json and report.svg agree, episodes without attempts have
//! no success rate, events and stops are typed JSON, an empty shard reports null / 0, stderr
//! says what is left in the bin and (without a terminal) one line per finished episode, the
//! progress callback reports picks as they happen, and the kinematic arm seals suction cups.

use pickcell::cell::Cell;
use pickcell::sim::episode::{run_episode_with_progress, PickProgress, SimTotal};
use pickcell::sim::{run_episode, ArmKind, EpisodeReport, EpisodeSettings};
use pickcell::viz::report::EpisodeSuccess;
use pickcell::viz::{render_report_svg, SimReportPlot};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pickcell_sim_report_{tag}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Runs `pickcell sim` (stderr is a pipe, not a terminal): exit code, stderr, report.json.
fn sim(out: &Path, extra: &[&str]) -> (Option<i32>, String, Value) {
    let o = Command::new(env!("CARGO_BIN_EXE_pickcell"))
        .arg("sim")
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .expect("the binary runs");
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    let text = std::fs::read_to_string(out.join("report.json"))
        .unwrap_or_else(|e| panic!("report.json is written: {e}\n{stderr}"));
    let json = serde_json::from_str(&text).expect("report.json parses");
    (o.status.code(), stderr, json)
}

fn svg_texts(svg: &str) -> Vec<(String, f64)> {
    let doc = roxmltree::Document::parse(svg).expect("report.svg is XML");
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| {
            let y = n
                .attribute("y")
                .and_then(|y| y.parse().ok())
                .unwrap_or(f64::NAN);
            (n.text().unwrap_or("").trim().to_string(), y)
        })
        .collect()
}

fn percent(r: f64) -> String {
    format!("{:.1} %", 100.0 * r)
}

/// Two episodes of two bobbins on the default cell, short holds (shared by the tests below).
fn two_episodes() -> &'static (Option<i32>, String, Value) {
    static RUN: OnceLock<(Option<i32>, String, Value)> = OnceLock::new();
    RUN.get_or_init(|| {
        let out = out_dir("two_episodes");
        let (code, stderr, json) = sim(
            &out,
            &[
                "--episodes",
                "2",
                "--objects",
                "2",
                "--hold-time",
                "0.5",
                "--seed",
                "3",
            ],
        );
        eprintln!("{stderr}");
        (code, stderr, json)
    })
}

/// An episode whose perception never sees anything: it stops with the bin "empty" and no
/// attempt.
fn attemptless_faults(dir: &Path) -> PathBuf {
    let p = dir.join("dropout.toml");
    std::fs::write(&p, "[perception_dropout]\nprobability = 1.0\n").expect("faults file");
    p
}

#[test]
fn an_episode_without_attempts_has_no_success_rate_in_json_nor_svg() {
    let out = out_dir("attemptless");
    let faults = attemptless_faults(&out);
    let (_, stderr, json) = sim(
        &out,
        &[
            "--objects",
            "1",
            "--hold-time",
            "0.5",
            "--faults",
            faults.to_str().expect("utf-8 path"),
        ],
    );
    let ep = &json["episodes"][0];
    assert_eq!(ep["attempts"], 0, "{stderr}");
    assert!(ep["success_rate"].is_null(), "{}", ep["success_rate"]);
    assert!(json["total"]["success_rate"].is_null());
    assert!(json["total"]["mean_episode_success_rate"].is_null());
    let svg = std::fs::read_to_string(out.join("report.svg")).expect("report.svg");
    let texts: Vec<String> = svg_texts(&svg).into_iter().map(|(t, _)| t).collect();
    assert!(texts.iter().any(|t| t == "no attempts"), "{texts:?}");
    assert!(
        !texts.iter().any(|t| t == "0 %" || t.contains("mean 0.0 %")),
        "an attempt-less episode drawn as 0 %: {texts:?}"
    );
}

#[test]
fn a_run_with_an_attemptless_episode_has_the_same_success_in_json_and_svg() {
    let cell = Cell::resolve("aubo_i3_bobbins").expect("built-in cell");
    let mut s = EpisodeSettings::new(3, 1);
    s.grasp.hold_time = 0.5;
    let picked = run_episode(&cell, &s).expect("episode runs");
    assert!(picked.attempts > 0, "{picked:?}");
    let dir = out_dir("mixed");
    s.faults = pickcell::sim::FaultConfig::load(&attemptless_faults(&dir)).expect("faults");
    let idle = run_episode(&cell, &s).expect("episode runs");
    assert_eq!(idle.attempts, 0, "{idle:?}");
    let reports = [picked.clone(), idle];
    let total = serde_json::to_value(SimTotal::of(&reports, 1.0)).expect("total serialises");
    // The rates from the episodes' own counts: the idle episode counts in neither.
    let rate = picked.successes as f64 / picked.attempts as f64;
    assert_eq!(total["success_rate"].as_f64(), Some(rate));
    assert_eq!(total["mean_episode_success_rate"].as_f64(), Some(rate));
    let plot = SimReportPlot::from_episodes(&[(0, &reports[0]), (1, &reports[1])]);
    let texts: Vec<String> = svg_texts(&render_report_svg(&plot).expect("renders"))
        .into_iter()
        .map(|(t, _)| t)
        .collect();
    let title = texts
        .iter()
        .find(|t| t.starts_with("simulation report"))
        .expect("title");
    assert!(
        title.contains(&format!("success {}", percent(rate)))
            && title.contains(&format!("mean per episode {}", percent(rate))),
        "{title}"
    );
    assert!(
        texts.contains(&format!("mean {}", percent(rate))),
        "{texts:?}"
    );
    assert!(texts.iter().any(|t| t == "no attempts"), "{texts:?}");
}

/// Every string in `v`, with its path.
fn strings<'a>(v: &'a Value, path: String, out: &mut Vec<(String, &'a str)>) {
    match v {
        Value::String(s) => out.push((path, s)),
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                strings(x, format!("{path}[{i}]"), out);
            }
        }
        Value::Object(o) => {
            for (k, x) in o {
                strings(x, format!("{path}.{k}"), out);
            }
        }
        _ => {}
    }
}

/// Rust's `{:?}` of a struct or an option, e.g. `Rejection { object_id: 0, .. }`, `Some(3)`.
fn looks_like_debug(s: &str) -> bool {
    let struct_like = s
        .split(" { ")
        .nth(1)
        .is_some_and(|rest| rest.contains(": "));
    struct_like || s.contains("Some(") || s == "Holding" || s == "Empty" || s == "BinEmpty"
}

#[test]
fn events_and_stops_serialize_as_objects_with_named_fields() {
    let (_, stderr, json) = two_episodes();
    let episodes = json["episodes"].as_array().expect("episodes");
    assert!(!episodes.is_empty(), "{stderr}");
    for ep in episodes {
        let events = ep["events"].as_array().expect("events");
        assert!(!events.is_empty());
        for e in events {
            assert!(e["time"].is_f64(), "{e}");
            assert!(e["event"].is_string(), "an event without its name: {e}");
        }
        let names: Vec<&str> = events.iter().filter_map(|e| e["event"].as_str()).collect();
        for want in ["view", "perceive", "done"] {
            assert!(names.contains(&want), "no '{want}' event in {names:?}");
        }
        let done = events.last().expect("an event");
        assert_eq!(done["event"], "done");
        assert_eq!(done["stop"], ep["stop"], "the last event carries the stop");
        assert!(ep["stop"]["reason"].is_string(), "{}", ep["stop"]);
        if let Some(lift) = events.iter().find(|e| e["event"] == "lift") {
            assert!(
                ["holding", "empty"].contains(&lift["gripper"].as_str().unwrap_or("")),
                "{lift}"
            );
        }
        let mut all = Vec::new();
        strings(&ep["events"], "events".into(), &mut all);
        strings(&ep["stop"], "stop".into(), &mut all);
        for (path, s) in all {
            assert!(!looks_like_debug(s), "Rust debug text at {path}: {s}");
        }
    }
}

#[test]
fn an_empty_shard_reports_null_success_rate_and_zero_sim_time() {
    let out = out_dir("empty_shard");
    let (code, stderr, json) = sim(&out, &["--episodes", "1", "--shard", "1/2"]);
    assert_eq!(code, Some(0), "{stderr}");
    let t = &json["total"];
    assert_eq!(t["episodes"], 0);
    assert!(t["success_rate"].is_null(), "{}", t["success_rate"]);
    // Written as 0.0, not -0.0.
    assert_eq!(t["sim_time"].to_string(), "0.0");
    assert!(t["mean_cycle_time"].is_null() && t["real_time_factor"].is_null());
}

#[test]
fn the_stderr_summary_names_what_is_placed_and_left_in_the_bin() {
    let (_, stderr, json) = two_episodes();
    let t = &json["total"];
    let want = format!(
        "placed {} of {} objects, {} left in the bin",
        t["placed"], t["objects"], t["remaining_in_bin"]
    );
    let last = stderr.lines().last().unwrap_or("");
    assert!(
        last.starts_with("aubo_i3_bobbins: ") && last.contains(&want),
        "the summary line '{last}' lacks '{want}'"
    );
}

#[test]
fn without_a_terminal_each_finished_episode_gets_one_stderr_line() {
    let (_, stderr, json) = two_episodes();
    for ep in json["episodes"].as_array().expect("episodes") {
        let k = &ep["episode"];
        let lines: Vec<&str> = stderr
            .lines()
            .filter(|l| l.starts_with(&format!("episode {k} ")))
            .collect();
        assert_eq!(lines.len(), 1, "episode {k}: {lines:?}\n{stderr}");
        let want = format!(
            "placed {} of {} objects, {} left in the bin",
            ep["placed"], ep["objects"], ep["remaining_in_bin"]
        );
        assert!(lines[0].contains(&want), "'{}' lacks '{want}'", lines[0]);
    }
}

#[test]
fn the_progress_callback_reports_each_pick_as_it_happens() {
    let cell = Cell::resolve("aubo_i3_bobbins").expect("built-in cell");
    let mut s = EpisodeSettings::new(3, 2);
    s.grasp.hold_time = 0.5;
    let mut seen: Vec<PickProgress> = Vec::new();
    let r = run_episode_with_progress(&cell, &s, &mut |p| seen.push(p)).expect("episode runs");
    assert!(r.attempts > 0, "{r:?}");
    assert_eq!(seen.len(), r.attempts, "one report per attempt: {seen:?}");
    for (i, (p, truth)) in seen.iter().zip(&r.attempts_detail).enumerate() {
        assert_eq!(p.attempts, i + 1);
        assert_eq!(p.success, truth.success, "attempt {i}");
        let placed_so_far = r.attempts_detail[..=i].iter().filter(|t| t.success).count();
        assert_eq!(p.placed, placed_so_far, "attempt {i}");
    }
    // As they happen: at increasing simulated times, each before the end of the episode.
    assert!(
        seen.windows(2).all(|w| w[0].sim_time < w[1].sim_time),
        "{seen:?}"
    );
    assert!(seen
        .iter()
        .all(|p| p.sim_time > 0.0 && p.sim_time <= r.sim_time));
}

fn plot_texts(plot: &SimReportPlot) -> Vec<(String, f64)> {
    svg_texts(&render_report_svg(plot).expect("renders"))
}

#[test]
fn a_single_failure_cause_is_labelled_beside_its_bar() {
    let plot = SimReportPlot {
        episodes: vec![EpisodeSuccess {
            episode: 0,
            attempts: 3,
            successes: 1,
        }],
        failures_by_cause: vec![("missed".into(), 2)],
        cycle_times_s: vec![12.0],
    };
    let texts = plot_texts(&plot);
    assert!(texts.iter().any(|(t, _)| t == "missed"), "{texts:?}");
}

#[test]
fn the_histogram_median_and_mean_labels_are_on_separate_lines() {
    // Equal times: median = mean, the worst case.
    let plot = SimReportPlot {
        episodes: vec![EpisodeSuccess {
            episode: 0,
            attempts: 3,
            successes: 3,
        }],
        failures_by_cause: vec![],
        cycle_times_s: vec![20.4, 20.4, 20.4],
    };
    let texts = plot_texts(&plot);
    let y = |want: &str| {
        texts
            .iter()
            .find(|(t, _)| t == want)
            .map(|(_, y)| *y)
            .unwrap_or_else(|| panic!("no '{want}' in {texts:?}"))
    };
    let (median, mean) = (y("median 20.4 s"), y("mean 20.4 s"));
    assert!(
        (median - mean).abs() >= 13.0,
        "the labels share a line: y {median} and {mean}"
    );
}

#[test]
fn the_plot_numbers_episodes_as_report_json_does() {
    // Shard 1/2 of six episodes: 1, 3 and 5.
    let plot = SimReportPlot {
        episodes: [1, 3, 5]
            .into_iter()
            .map(|k| EpisodeSuccess {
                episode: k,
                attempts: 2,
                successes: 2,
            })
            .collect(),
        failures_by_cause: vec![],
        cycle_times_s: vec![10.0; 6],
    };
    let texts = plot_texts(&plot);
    // The episode axis: the tick labels on the row of the first bar's.
    let (_, row) = texts
        .iter()
        .find(|(t, _)| t == "episode")
        .map(|_| {
            texts
                .iter()
                .skip_while(|(t, _)| t != "100")
                .nth(1)
                .expect("a tick after the y axis")
        })
        .expect("an episode axis");
    let ticks: Vec<&str> = texts
        .iter()
        .filter(|(_, y)| y == row)
        .map(|(t, _)| t.as_str())
        .collect();
    assert_eq!(ticks, ["1", "3", "5"], "{texts:?}");
    // And the CLI's JSON numbers them the same way, from 0.
    let (_, _, json) = two_episodes();
    let numbers: Vec<u64> = json["episodes"]
        .as_array()
        .expect("episodes")
        .iter()
        .filter_map(|e| e["episode"].as_u64())
        .collect();
    assert_eq!(numbers, vec![0, 1]);
}

/// The ideal arm with the DENSO cell's suction cup: seals must hold (they all broke with
/// "pull 1387 N" when the cup's joint pulled against a kinematic flange with no velocity).
#[test]
fn the_kinematic_arm_seals_and_places_on_the_denso_cell() {
    let cell = Cell::resolve("denso_vs6556_usb_packs").expect("built-in cell");
    let mut s = EpisodeSettings::new(3, 2);
    s.arm = ArmKind::Kinematic;
    s.grasp.hold_time = 0.5;
    let r: EpisodeReport = run_episode(&cell, &s).expect("episode runs");
    eprintln!(
        "placed {}/{} in {} attempts, failures {:?}",
        r.placed, r.objects, r.attempts, r.failures_by_cause
    );
    for t in &r.attempts_detail {
        assert!(
            !t.detail.contains("seal broke"),
            "attempt {}: {}",
            t.attempt,
            t.detail
        );
    }
    assert!(r.placed >= 1, "nothing placed: {:?}", r.failures_by_cause);
    assert_eq!(r.collisions, 0, "{:?}", r.collision_events);
}
