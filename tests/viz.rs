//! Plots and replay: `pickcell plan --out DIR` writes joints.svg, tcp.svg and tracking.svg that
//! parse as SVG and hold the expected series; `--no-plots` writes none; report.svg from a
//! hand-built simulation report; with the `rerun` feature, `--rrd` writes a recording.

use pickcell::cell::Cell;
use pickcell::viz::report::EpisodeSuccess;
use pickcell::viz::{render_report_svg, write_report_svg, SimReportPlot};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const CELL: &str = "aubo_i3_bobbins";
const PERCEPTION: &str = "tests/data/perception/aubo_i3_bobbins.json";

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pickcell_viz_test_{tag}"));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn plan(out: &Path, extra: &[&str]) -> (Output, serde_json::Value) {
    let output = Command::new(env!("CARGO_BIN_EXE_pickcell"))
        .args(["plan", "--cell", CELL, "--perception", PERCEPTION, "--out"])
        .arg(out)
        .args(extra)
        .output()
        .expect("the binary runs");
    let stdout = String::from_utf8_lossy(&output.stdout).to_string();
    let line = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| {
        panic!(
            "stdout is one JSON object ({e}): {stdout}\nstderr: {}",
            String::from_utf8_lossy(&output.stderr)
        )
    });
    (output, line)
}

fn texts(doc: &roxmltree::Document) -> Vec<String> {
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| n.text().unwrap_or("").trim().to_string())
        .collect()
}

/// Polylines with at least `min_points` vertices: the data series (limit and phase lines have 2).
fn series(doc: &roxmltree::Document, min_points: usize) -> Vec<(String, usize)> {
    doc.descendants()
        .filter(|n| n.has_tag_name("polyline"))
        .filter_map(|n| {
            let pts = n.attribute("points")?.split_whitespace().count();
            (pts >= min_points).then(|| (n.attribute("stroke").unwrap_or("").to_string(), pts))
        })
        .collect()
}

fn parse(path: &Path) -> String {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{} is written: {e}", path.display()));
    if let Err(e) = roxmltree::Document::parse(&text) {
        panic!("{} is not XML: {e}", path.display());
    }
    text
}

#[test]
fn plan_writes_three_plots_with_one_series_per_joint() {
    let out = out_dir("plots");
    let (output, line) = plan(&out, &[]);
    assert_eq!(output.status.code(), Some(0), "{line}");
    let listed: Vec<&str> = line["plots"]
        .as_array()
        .expect("plots listed on stdout")
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    assert_eq!(listed.len(), 3, "{line}");
    let cell = Cell::resolve(CELL).unwrap();
    let n = cell.robot.dof();
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plan.json")).unwrap()).unwrap();
    let samples = plan["plan"]["tracking"]["samples"].as_u64().unwrap() as usize;
    assert!(samples > 1000, "a real trajectory: {samples} samples");

    // joints.svg: a labelled panel per joint and quantity, each with its series.
    let text = parse(&out.join("joints.svg"));
    let doc = roxmltree::Document::parse(&text).unwrap();
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    let labels = texts(&doc);
    for name in &cell.robot.joint_names {
        for quantity in ["position", "velocity", "acceleration"] {
            let want = format!("{name} · {quantity}");
            assert!(
                labels.contains(&want),
                "joints.svg lacks the panel '{want}'"
            );
        }
    }
    // Units on the y axes, one per panel.
    for unit in ["rad", "rad/s", "rad/s²"] {
        let count = labels.iter().filter(|t| *t == unit).count();
        assert_eq!(count, n, "'{unit}' axis labels");
    }
    let s = series(&doc, 50);
    assert_eq!(s.len(), 3 * n, "one series per joint and quantity: {s:?}");
    // The three series of a joint share its colour; the joints' colours differ.
    let mut colours: Vec<&str> = s.iter().map(|(c, _)| c.as_str()).collect();
    colours.dedup();
    assert_eq!(colours.len(), n, "{colours:?}");
    // Decimated for size but not down to nothing.
    assert!(
        s.iter().all(|(_, k)| *k >= 200 && *k <= 3 * 450 + 2),
        "{s:?}"
    );
    for label in ["t (s)", "approach", "grasp", "lifted"] {
        assert!(
            labels.iter().any(|t| t == label),
            "joints.svg lacks '{label}'"
        );
    }
    assert!(
        labels.iter().any(|t| t.contains("view → approach")),
        "phase legend"
    );
    assert!(labels.iter().any(|t| t.contains("% of limit")));

    // tracking.svg: position error in mm and orientation error in deg.
    let text = parse(&out.join("tracking.svg"));
    let doc = roxmltree::Document::parse(&text).unwrap();
    let labels = texts(&doc);
    for want in ["position error (mm)", "orientation error (deg)", "t (s)"] {
        assert!(
            labels.iter().any(|t| t == want),
            "tracking.svg lacks '{want}'"
        );
    }
    assert_eq!(series(&doc, 50).len(), 2);

    // tcp.svg: top and side views, the bin, the approach point, the grasp frames.
    let text = parse(&out.join("tcp.svg"));
    let doc = roxmltree::Document::parse(&text).unwrap();
    let labels = texts(&doc);
    for want in [
        "top view (x-y)",
        "side view (x-z)",
        "x (m)",
        "y (m)",
        "z (m)",
        "bin",
        "chosen grasp frame",
        "approach point",
    ] {
        assert!(labels.iter().any(|t| t == want), "tcp.svg lacks '{want}'");
    }
    let chosen = plan["chosen"]["object_id"].as_u64().unwrap();
    assert!(
        labels
            .iter()
            .any(|t| t.starts_with("chosen:") && t.contains(&format!("obj {chosen} "))),
        "the chosen grasp is labelled with its object: {labels:?}"
    );
    // One path per phase, named in the legend and drawn in both views (the lift and the move
    // back, which retrace the way in, dashed).
    let phases = plan["plan"]["phases"].as_array().unwrap();
    for p in phases {
        let name = p["name"].as_str().unwrap();
        let words = match name {
            "view_to_approach" => "TCP: view → approach",
            "approach_to_grasp" => "TCP: approach → grasp",
            "lift" => "TCP: lift",
            "to_view" => "TCP: back to view",
            other => panic!("unexpected phase {other}"),
        };
        assert!(labels.iter().any(|t| t == words), "tcp.svg lacks '{words}'");
    }
    assert_eq!(series(&doc, 20).len(), 2 * (phases.len() - 2));
}

#[test]
fn no_plots_writes_none_and_removes_stale_ones() {
    let out = out_dir("no_plots");
    let (output, line) = plan(&out, &[]);
    assert_eq!(output.status.code(), Some(0), "{line}");
    assert!(out.join("joints.svg").exists());
    let (output, line) = plan(&out, &["--no-plots"]);
    assert_eq!(output.status.code(), Some(0), "{line}");
    assert_eq!(line["plots"], serde_json::json!([]));
    for f in ["joints.svg", "tcp.svg", "tracking.svg"] {
        assert!(!out.join(f).exists(), "{f} written despite --no-plots");
    }
    assert!(out.join("plan.json").exists() && out.join("trajectory.csv").exists());
}

#[test]
fn report_svg_shows_episodes_failures_and_cycle_times() {
    let plot = SimReportPlot {
        // Success rates 1, 0.5, 1, 0.75, 1, 0, 1, 1.
        episodes: [
            (4, 4),
            (2, 1),
            (1, 1),
            (4, 3),
            (1, 1),
            (1, 0),
            (1, 1),
            (1, 1),
        ]
        .into_iter()
        .enumerate()
        .map(|(episode, (attempts, successes))| EpisodeSuccess {
            episode,
            attempts,
            successes,
        })
        .collect(),
        failures_by_cause: vec![
            ("grasp slipped during lift".into(), 3),
            ("no grasp candidate".into(), 1),
            ("collision with bin wall".into(), 2),
        ],
        cycle_times_s: (0..40).map(|k| 6.0 + 0.1 * (k % 9) as f64).collect(),
    };
    let out = out_dir("report");
    std::fs::create_dir_all(&out).unwrap();
    write_report_svg(&out.join("report.svg"), &plot).unwrap();
    let text = parse(&out.join("report.svg"));
    assert_eq!(
        text,
        render_report_svg(&plot).unwrap(),
        "the file is the rendering"
    );
    let doc = roxmltree::Document::parse(&text).unwrap();
    let labels = texts(&doc);
    for want in [
        "success rate per episode (%)",
        "failures by cause (count)",
        "cycle time per pick",
        "cycle time per pick (s)",
        "episode",
        "picks",
        "grasp slipped during lift",
        "no grasp candidate",
        "collision with bin wall",
    ] {
        assert!(
            labels.iter().any(|t| t == want),
            "report.svg lacks '{want}': {labels:?}"
        );
    }
    // Mean success 6.25 / 8.
    assert!(labels.iter().any(|t| t == "mean 78.1 %"), "{labels:?}");
    // The causes' counts are drawn beside their bars.
    for n in ["3", "2", "1"] {
        assert!(labels.iter().any(|t| t == n));
    }
    // One bar per episode plus one per cause plus histogram bars (filled rects).
    let rects = doc
        .descendants()
        .filter(|n| n.has_tag_name("rect") && n.attribute("fill") != Some("none"))
        .count();
    assert!(rects >= 8 + 3 + 5, "{rects} filled rects");

    // Bad input is named, not drawn.
    let bad = SimReportPlot {
        cycle_times_s: vec![1.0, f64::NAN],
        ..SimReportPlot::default()
    };
    let e = render_report_svg(&bad).unwrap_err().to_string();
    assert!(e.contains("cycle_times_s[1]"), "{e}");
    // An empty report still renders, saying there is no data.
    let empty = render_report_svg(&SimReportPlot::default()).unwrap();
    let doc = roxmltree::Document::parse(&empty).unwrap();
    assert!(texts(&doc).iter().any(|t| t == "no episodes"));
}

/// The replay's scene from the library, for the default build too: the arm at 30 Hz along the
/// whole motion, every link primitive plus the tool and the camera housing in each frame, the
/// bin, the capture with its depth image.
#[test]
fn replay_scene_follows_the_plan() {
    use pickcell::cell::{collision_scene, plan_pick, plan_settings, PickMotion};
    use pickcell::perception::PerceptionInput;
    use pickcell::viz::{replay_scene, CaptureInput, ShapeKind};

    let cell = Cell::resolve(CELL).unwrap();
    let path = Path::new(PERCEPTION);
    let input = PerceptionInput::from_file(path).unwrap();
    let depth = input.load_depth(path.parent().unwrap()).unwrap();
    let q0 = cell.view_configurations[0].clone();
    let settings = plan_settings(&cell).unwrap();
    let scene = collision_scene(&cell).unwrap();
    let pick = plan_pick(
        &cell,
        &scene,
        &input,
        depth.as_ref().map(|(i, c)| (i, *c)),
        &q0,
        &settings,
    )
    .unwrap();
    let PickMotion::Grasp { plan, .. } = &pick.motion else {
        panic!("the example plans a grasp");
    };
    let duration = *plan.result.samples.t.last().unwrap();
    let capture = CaptureInput {
        input: &input,
        depth: depth.as_ref().map(|(i, c)| (i, *c)),
    };
    let r = replay_scene(&cell, &pick, Some(capture), &q0, 30.0).unwrap();
    r.validate().unwrap();
    // A frame every 1/30 s, to within a controller tick, the last one at the end.
    let dt = plan.result.samples.dt;
    let gaps: Vec<f64> = r.frames.windows(2).map(|w| w[1].t - w[0].t).collect();
    let (last, regular) = gaps.split_last().unwrap();
    assert!(
        regular.iter().all(|g| (g - 1.0 / 30.0).abs() <= dt + 1e-9),
        "frame spacing {regular:?}"
    );
    assert!(*last > 0.0 && *last <= 1.0 / 30.0 + dt);
    assert_eq!(
        r.frames.last().unwrap().t,
        duration,
        "the last sample is shown"
    );
    let link_shapes: usize = cell.robot.links.iter().map(|l| l.shapes.len()).sum();
    let first = &r.frames[0];
    assert!(
        first.shapes.len() > link_shapes,
        "links plus tool and housing"
    );
    assert!(first.shapes.iter().any(|s| s.name == "camera.body"));
    assert!(first.shapes.iter().any(|s| s.name.starts_with("tool.")));
    assert!(r
        .frames
        .iter()
        .all(|f| f.shapes.len() == first.shapes.len()));
    // The arm moves: the TCP at the grasp frame is where the chosen grasp is.
    let at_grasp = r
        .frames
        .iter()
        .min_by(|a, b| {
            let d = |f: &pickcell::viz::ReplayFrame| {
                let g = plan.path.base_T_grasp.translation.vector;
                let p = f.base_T_tcp;
                ((p[0] - g.x).powi(2) + (p[1] - g.y).powi(2) + (p[2] - g.z).powi(2)).sqrt()
            };
            d(a).total_cmp(&d(b))
        })
        .unwrap();
    let g = plan.path.base_T_grasp.translation.vector;
    let p = at_grasp.base_T_tcp;
    let miss = ((p[0] - g.x).powi(2) + (p[1] - g.y).powi(2) + (p[2] - g.z).powi(2)).sqrt();
    assert!(miss < 2e-3, "closest frame is {miss} m from the grasp");
    // The bin's floor and four walls, then the cell's other obstacles.
    assert_eq!(r.bin.len(), 5 + cell.config.obstacles.len());
    assert!(r.bin[..5]
        .iter()
        .all(|s| matches!(s.kind, ShapeKind::Box { .. })));
    for (o, s) in cell.config.obstacles.iter().zip(&r.bin[5..]) {
        assert_eq!(s.name, o.name);
    }
    assert!(!r.objects.is_empty());
    let c = r.capture.as_ref().expect("capture");
    let d = c.depth.as_ref().expect("the example has a depth image");
    assert_eq!(d.meters.len(), d.width * d.height);
    assert!(c.keypoints.iter().any(|(_, k)| !k.is_empty()));
    let tcp = r.tcp.as_ref().unwrap();
    assert_eq!(tcp.grasps.iter().filter(|g| g.chosen).count(), 1);
}

#[cfg(not(feature = "rerun"))]
#[test]
fn rrd_without_the_feature_is_bad_input() {
    let out = out_dir("rrd_off");
    let (output, _) = {
        let o = Command::new(env!("CARGO_BIN_EXE_pickcell"))
            .args(["plan", "--cell", CELL, "--perception", PERCEPTION, "--out"])
            .arg(&out)
            .arg("--rrd")
            .arg(out.join("plan.rrd"))
            .output()
            .unwrap();
        (o, ())
    };
    assert_eq!(output.status.code(), Some(2));
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(err.contains("--features rerun"), "{err}");
}

#[cfg(feature = "rerun")]
#[test]
fn rrd_recording_is_written_and_not_empty() {
    let out = out_dir("rrd");
    let rrd = out.join("plan.rrd");
    let (output, line) = plan(&out, &["--rrd", rrd.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(0), "{line}");
    assert_eq!(line["rrd"].as_str(), rrd.to_str());
    let bytes = std::fs::read(&rrd).expect("recording written");
    // A recording of the bin, the arm over ~10 s at 30 Hz and the capture is far more than a
    // header.
    assert!(bytes.len() > 50_000, "{} bytes", bytes.len());
    assert_eq!(&bytes[..4], b"RRF2", "rrd magic");
}
