//! `joints.svg`: one row per joint, position / velocity / acceleration over time, each with its
//! limits and the phases of the motion.

use super::style::{self, anchored, bold, font, range_with_limits, series_colour, short};
use super::{check_finite, check_phases, decimate_min_max, drawing, invalid, PhaseMark, VizError};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use std::path::Path;

const PLOT: &str = "joints.svg";

/// One joint's samples (aligned with [`JointsPlot::t`]) and limits.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSeries {
    pub name: String,
    /// Unit of the position: "rad" (revolute) or "m" (prismatic).
    pub unit: String,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub acceleration: Vec<f64>,
    /// Position limits (infinite for a continuous joint).
    pub lower: f64,
    pub upper: f64,
    pub velocity_limit: Option<f64>,
    pub acceleration_limit: Option<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct JointsPlot {
    pub title: String,
    /// Sample times (s).
    pub t: Vec<f64>,
    pub joints: Vec<JointSeries>,
    pub phases: Vec<PhaseMark>,
}

impl JointsPlot {
    pub fn validate(&self) -> Result<(), VizError> {
        if self.t.is_empty() {
            return Err(invalid(PLOT, "t", "no samples"));
        }
        if self.joints.is_empty() {
            return Err(invalid(PLOT, "joints", "no joints"));
        }
        check_finite(PLOT, "t", &self.t)?;
        check_phases(PLOT, &self.phases)?;
        let n = self.t.len();
        for j in &self.joints {
            for (what, v) in [
                ("position", &j.position),
                ("velocity", &j.velocity),
                ("acceleration", &j.acceleration),
            ] {
                if v.len() != n {
                    return Err(invalid(
                        PLOT,
                        format!("joint '{}' {what}", j.name),
                        format!("has {} samples, t has {n}", v.len()),
                    ));
                }
                check_finite(PLOT, &format!("joint '{}' {what}", j.name), v)?;
            }
            if j.lower.is_nan() || j.upper.is_nan() || j.lower > j.upper {
                return Err(invalid(
                    PLOT,
                    format!("joint '{}' limits", j.name),
                    format!("need lower <= upper, got [{}, {}]", j.lower, j.upper),
                ));
            }
        }
        Ok(())
    }
}

/// One panel of a joint's row: quantity, unit, samples, limits, smallest y span.
type Panel<'a> = (&'static str, String, &'a [f64], Vec<f64>, f64);

const WIDTH: u32 = 1800;
const HEADER: u32 = 70;
const ROW: u32 = 185;
/// Points kept per series (min-max decimated): a few per pixel column of a panel.
const BUCKETS: usize = 450;

/// "37", or "0.4" below one per cent, so that a small use does not read as none.
fn percent(p: f64) -> String {
    if p < 1.0 {
        format!("{p:.1}")
    } else {
        format!("{p:.0}")
    }
}

/// The plot as SVG text.
pub fn render_joints_svg(plot: &JointsPlot) -> Result<String, VizError> {
    plot.validate()?;
    let n = plot.joints.len();
    let height = HEADER + ROW * n as u32 + 20;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        draw(&root, plot).map_err(drawing(PLOT))?;
        root.present().map_err(drawing(PLOT))?;
    }
    Ok(svg)
}

pub fn write_joints_svg(path: &Path, plot: &JointsPlot) -> Result<(), VizError> {
    super::write_svg(path, &render_joints_svg(plot)?)
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    plot: &JointsPlot,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (header, body) = root.split_vertically(HEADER);
    header.draw(&Text::new(
        plot.title.clone(),
        (14, 8),
        anchored(bold(20), HPos::Left, VPos::Top),
    ))?;
    style::draw_phase_legend(&header, &plot.phases, (14, 50))?;
    let n = plot.joints.len();
    let rows = body.split_evenly((n, 3));
    let t0 = plot.t[0];
    let t1 = plot.t[plot.t.len() - 1].max(t0 + 1e-3);
    for (i, j) in plot.joints.iter().enumerate() {
        let last_row = i + 1 == n;
        let colour = series_colour(i);
        let rotational = j.unit == "rad";
        let unit = j.unit.as_str();
        let panels: [Panel<'_>; 3] = [
            (
                "position",
                unit.to_string(),
                &j.position,
                vec![j.lower, j.upper],
                if rotational { 0.2 } else { 0.02 },
            ),
            (
                "velocity",
                format!("{unit}/s"),
                &j.velocity,
                j.velocity_limit.map(|v| vec![-v, v]).unwrap_or_default(),
                if rotational { 0.05 } else { 0.005 },
            ),
            (
                "acceleration",
                format!("{unit}/s²"),
                &j.acceleration,
                j.acceleration_limit
                    .map(|v| vec![-v, v])
                    .unwrap_or_default(),
                if rotational { 0.2 } else { 0.02 },
            ),
        ];
        for (c, (quantity, qunit, values, limits, min_span)) in panels.into_iter().enumerate() {
            let area = &rows[i * 3 + c];
            let r = range_with_limits(values, &limits, min_span);
            let mut chart = ChartBuilder::on(area)
                .margin_left(6)
                .margin_right(14)
                .margin_top(style::PANEL_TITLE)
                .x_label_area_size(if last_row { 38 } else { 20 })
                .y_label_area_size(62)
                .build_cartesian_2d(t0..t1, r.lo..r.hi)?;
            style::draw_phases(&mut chart, &plot.phases, (r.lo, r.hi), i == 0)?;
            let ticks = style::tick_formatter(r.hi - r.lo);
            let mut mesh = chart.configure_mesh();
            mesh.light_line_style(style::GRID.mix(0.0))
                .bold_line_style(style::GRID)
                .x_labels(8)
                .y_labels(5)
                .label_style(font(12))
                .axis_desc_style(font(13))
                .y_desc(qunit.clone())
                .y_label_formatter(&ticks);
            if last_row {
                mesh.x_desc("t (s)");
            }
            mesh.draw()?;
            for &l in &r.shown {
                style::draw_limit_line(&mut chart, l, (t0, t1))?;
            }
            let idx = decimate_min_max(values, BUCKETS);
            chart.draw_series(LineSeries::new(
                idx.iter().map(|&k| (plot.t[k], values[k])),
                colour.stroke_width(2),
            ))?;
            // Peak use of the limit, and whether the limits are in view, in words.
            let peak = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let off = match (
                r.off_scale.iter().any(|l| *l > r.hi),
                r.off_scale.iter().any(|l| *l < r.lo),
            ) {
                (true, true) => ", off scale",
                (true, false) => ", upper off scale",
                (false, true) => ", lower off scale",
                (false, false) => "",
            };
            let (note, over) = if c > 0 {
                match limits.last().filter(|l| **l > 0.0) {
                    Some(lim) => (
                        format!(
                            "peak {} = {} % of limit ±{}{off}",
                            short(peak),
                            percent(100.0 * peak / lim),
                            short(*lim)
                        ),
                        peak > *lim,
                    ),
                    None => (format!("peak {} (no limit given)", short(peak)), false),
                }
            } else if j.lower.is_finite() {
                let outside = values.iter().any(|v| *v < j.lower || *v > j.upper);
                (
                    format!("limits [{}, {}]{off}", short(j.lower), short(j.upper)),
                    outside,
                )
            } else {
                ("continuous joint (no position limits)".into(), false)
            };
            style::panel_title(
                area,
                (&format!("{} · {quantity}", j.name), &colour),
                68,
                (&note, if over { &style::LIMIT } else { &style::MUTED }),
            )?;
        }
    }
    Ok(())
}
