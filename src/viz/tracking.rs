//! `tracking.svg`: TCP position error (mm) and orientation error (deg) over time, with the
//! thresholds the plan was checked against and the phases.

use super::style::{self, anchored, bold, font, padded, short};
use super::{check_finite, check_phases, decimate_min_max, drawing, invalid, PhaseMark, VizError};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use std::path::Path;

const PLOT: &str = "tracking.svg";

#[derive(Debug, Clone, PartialEq)]
pub struct TrackingPlot {
    pub title: String,
    /// Sample times (s).
    pub t: Vec<f64>,
    /// Distance between desired and reached TCP position per sample (m).
    pub position_error: Vec<f64>,
    /// Angle between desired and reached TCP orientation per sample (rad).
    pub orientation_error: Vec<f64>,
    /// The largest errors allowed on any sample (m, rad), drawn as limits when given.
    pub max_position_error: Option<f64>,
    pub max_orientation_error: Option<f64>,
    pub phases: Vec<PhaseMark>,
}

impl TrackingPlot {
    pub fn validate(&self) -> Result<(), VizError> {
        if self.t.is_empty() {
            return Err(invalid(PLOT, "t", "no samples"));
        }
        check_finite(PLOT, "t", &self.t)?;
        check_phases(PLOT, &self.phases)?;
        for (what, v) in [
            ("position_error", &self.position_error),
            ("orientation_error", &self.orientation_error),
        ] {
            if v.len() != self.t.len() {
                return Err(invalid(
                    PLOT,
                    what,
                    format!("has {} samples, t has {}", v.len(), self.t.len()),
                ));
            }
            check_finite(PLOT, what, v)?;
        }
        Ok(())
    }
}

const WIDTH: u32 = 1400;
const HEIGHT: u32 = 760;
const BUCKETS: usize = 700;

pub fn render_tracking_svg(plot: &TrackingPlot) -> Result<String, VizError> {
    plot.validate()?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, HEIGHT)).into_drawing_area();
        draw(&root, plot).map_err(drawing(PLOT))?;
        root.present().map_err(drawing(PLOT))?;
    }
    Ok(svg)
}

pub fn write_tracking_svg(path: &Path, plot: &TrackingPlot) -> Result<(), VizError> {
    super::write_svg(path, &render_tracking_svg(plot)?)
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    plot: &TrackingPlot,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (header, body) = root.split_vertically(70);
    header.draw(&Text::new(
        plot.title.clone(),
        (14, 8),
        anchored(bold(20), HPos::Left, VPos::Top),
    ))?;
    style::draw_phase_legend(&header, &plot.phases, (14, 50))?;
    let panels = body.split_evenly((2, 1));
    let t0 = plot.t[0];
    let t1 = plot.t[plot.t.len() - 1].max(t0 + 1e-3);
    let series = [
        (
            "position error",
            "mm",
            plot.position_error
                .iter()
                .map(|v| v * 1e3)
                .collect::<Vec<_>>(),
            plot.max_position_error.map(|v| v * 1e3),
            style::series_colour(0),
        ),
        (
            "orientation error",
            "deg",
            plot.orientation_error
                .iter()
                .map(|v| v.to_degrees())
                .collect(),
            plot.max_orientation_error.map(f64::to_degrees),
            style::series_colour(1),
        ),
    ];
    for (i, (name, unit, values, limit, colour)) in series.into_iter().enumerate() {
        let peak_k = values
            .iter()
            .enumerate()
            .fold(0, |m, (k, v)| if *v > values[m] { k } else { m });
        let peak = values[peak_k];
        // Errors are tiny next to their thresholds on a good plan: the axis follows the data,
        // and the threshold is drawn only when it is within reach.
        let top = match limit {
            Some(l) if l <= 4.0 * peak => l.max(peak),
            _ => peak,
        };
        let (_, hi) = padded(0.0, top, 1e-6, 0.08);
        let lo = 0.0;
        let mut chart = ChartBuilder::on(&panels[i])
            .margin_top(style::PANEL_TITLE)
            .margin_left(8)
            .margin_right(18)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(t0..t1, lo..hi)?;
        style::draw_phases(&mut chart, &plot.phases, (lo, hi), true)?;
        let ticks = style::tick_formatter(hi - lo);
        chart
            .configure_mesh()
            .light_line_style(style::GRID.mix(0.0))
            .bold_line_style(style::GRID)
            .x_labels(12)
            .y_labels(6)
            .label_style(font(13))
            .axis_desc_style(font(14))
            .x_desc("t (s)")
            .y_desc(format!("{name} ({unit})"))
            .y_label_formatter(&ticks)
            .draw()?;
        if let Some(l) = limit.filter(|l| *l <= hi) {
            style::draw_limit_line(&mut chart, l, (t0, t1))?;
        }
        let idx = decimate_min_max(&values, BUCKETS);
        chart.draw_series(LineSeries::new(
            idx.iter().map(|&k| (plot.t[k], values[k])),
            colour.stroke_width(2),
        ))?;
        chart.draw_series(std::iter::once(Circle::new(
            (plot.t[peak_k], peak),
            4,
            colour.filled(),
        )))?;
        let note = match limit {
            Some(l) => format!(
                "max {} {unit} at t = {:.3} s ({:.1} % of the {} {unit} allowed)",
                short(peak),
                plot.t[peak_k],
                100.0 * peak / l,
                short(l)
            ),
            None => format!("max {} {unit} at t = {:.3} s", short(peak), plot.t[peak_k]),
        };
        let over = limit.is_some_and(|l| peak > l);
        style::panel_title(
            &panels[i],
            (&format!("{name} ({unit})"), &colour),
            96,
            (&note, if over { &style::LIMIT } else { &style::TEXT }),
        )?;
    }
    Ok(())
}
