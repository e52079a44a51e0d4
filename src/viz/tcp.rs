//! `tcp.svg`: the TCP path seen from above (x-y) and from the side (x-z), at equal scale, with
//! the bin, the approach point, the grasp frames considered (the chosen one highlighted) and
//! the re-view circle.

use super::style::{self, anchored, bold, font};
use super::{drawing, invalid, VizError};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use std::path::Path;

const PLOT: &str = "tcp.svg";

/// A grasp frame considered by the planner (base frame, m).
#[derive(Debug, Clone, PartialEq)]
pub struct GraspMark {
    /// Rank and name, e.g. "#1 obj 3 rim".
    pub label: String,
    pub position: [f64; 3],
    /// The approach direction (z axis of the grasp frame, unit).
    pub z_axis: [f64; 3],
    /// The x axis of the grasp frame (unit): shows the tool's turn about the approach.
    pub x_axis: [f64; 3],
    pub chosen: bool,
}

/// The re-view motion: the circle the camera moves on and the arc it travels.
#[derive(Debug, Clone, PartialEq)]
pub struct ReviewCircleMark {
    /// The point the camera keeps looking at.
    pub centre: [f64; 3],
    /// The whole circle at the arc's radius, closed.
    pub circle: Vec<[f64; 3]>,
    /// The camera positions along the planned arc.
    pub camera_path: Vec<[f64; 3]>,
}

/// The TCP path of one phase.
#[derive(Debug, Clone, PartialEq)]
pub struct PathPiece {
    pub phase: String,
    pub points: Vec<[f64; 3]>,
    /// Drawn dashed, for a piece that retraces another (the lift runs back along the approach,
    /// the move back to the view pose near the first move).
    pub dashed: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TcpPlot {
    pub title: String,
    /// Name of the frame all points are in (e.g. "base").
    pub frame: String,
    pub path: Vec<PathPiece>,
    /// The bin's outline as 3D segments.
    pub bin_edges: Vec<[[f64; 3]; 2]>,
    pub start: Option<[f64; 3]>,
    pub approach: Option<[f64; 3]>,
    pub grasps: Vec<GraspMark>,
    /// Legend text of the highlighted grasp ("chosen grasp frame", or the one tried last when
    /// nothing planned).
    pub chosen_legend: String,
    pub review: Option<ReviewCircleMark>,
}

impl TcpPlot {
    fn points(&self) -> impl Iterator<Item = &[f64; 3]> {
        self.path
            .iter()
            .flat_map(|p| &p.points)
            .chain(self.bin_edges.iter().flatten())
            .chain(&self.start)
            .chain(&self.approach)
            .chain(self.grasps.iter().map(|g| &g.position))
            .chain(self.review.iter().flat_map(|r| {
                std::iter::once(&r.centre)
                    .chain(&r.circle)
                    .chain(&r.camera_path)
            }))
    }

    pub fn validate(&self) -> Result<(), VizError> {
        if self.points().next().is_none() {
            return Err(invalid(PLOT, "plot", "nothing to draw"));
        }
        for (i, piece) in self.path.iter().enumerate() {
            if let Some(k) = piece
                .points
                .iter()
                .position(|p| !p.iter().all(|v| v.is_finite()))
            {
                return Err(invalid(
                    PLOT,
                    format!("path[{i}] ({}) point {k}", piece.phase),
                    format!("is not finite ({:?})", piece.points[k]),
                ));
            }
        }
        if let Some(p) = self.points().find(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(invalid(PLOT, "point", format!("is not finite ({p:?})")));
        }
        for g in &self.grasps {
            if !g.z_axis.iter().chain(&g.x_axis).all(|v| v.is_finite()) {
                return Err(invalid(
                    PLOT,
                    format!("grasp {}", g.label),
                    "axis is not finite",
                ));
            }
        }
        Ok(())
    }
}

const WIDTH: u32 = 1500;
const HEIGHT: u32 = 820;
const HEADER: u32 = 88;
/// Drawn length of a grasp frame's approach axis and x axis (m).
const APPROACH_LEN: f64 = 0.06;
const X_AXIS_LEN: f64 = 0.03;

pub fn render_tcp_svg(plot: &TcpPlot) -> Result<String, VizError> {
    plot.validate()?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, HEIGHT)).into_drawing_area();
        draw(&root, plot).map_err(drawing(PLOT))?;
        root.present().map_err(drawing(PLOT))?;
    }
    Ok(svg)
}

pub fn write_tcp_svg(path: &Path, plot: &TcpPlot) -> Result<(), VizError> {
    super::write_svg(path, &render_tcp_svg(plot)?)
}

/// Axis ranges that contain `lo..hi` per axis with equal metres per pixel on both.
fn equal_scale(
    (ulo, uhi): (f64, f64),
    (vlo, vhi): (f64, f64),
    (w, h): (u32, u32),
) -> ((f64, f64), (f64, f64)) {
    let pad = 0.06;
    let (us, vs) = ((uhi - ulo).max(0.05), (vhi - vlo).max(0.05));
    let (uc, vc) = (0.5 * (ulo + uhi), 0.5 * (vlo + vhi));
    let scale = (us / w as f64).max(vs / h as f64) * (1.0 + 2.0 * pad);
    let (hu, hv) = (0.5 * scale * w as f64, 0.5 * scale * h as f64);
    ((uc - hu, uc + hu), (vc - hv, vc + hv))
}

const BIN: RGBColor = RGBColor(90, 90, 90);
const REVIEW: RGBColor = RGBColor(23, 150, 170);
const OTHER_GRASP: RGBColor = RGBColor(150, 150, 150);

fn grasp_style(chosen: bool) -> (RGBColor, u32) {
    if chosen {
        (style::LIMIT, 3)
    } else {
        (OTHER_GRASP, 1)
    }
}

/// One row of swatches and names for what the views show.
fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    plot: &TcpPlot,
    y: i32,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    enum Glyph {
        Line(RGBColor, u32, bool),
        Triangle(RGBColor),
        Dot(RGBColor),
    }
    let mut items: Vec<(String, Glyph)> = Vec::new();
    if !plot.bin_edges.is_empty() {
        items.push(("bin".into(), Glyph::Line(BIN, 1, false)));
    }
    for (i, p) in plot.path.iter().enumerate() {
        items.push((
            format!("TCP: {}", p.phase),
            Glyph::Line(style::series_colour(i), 2, p.dashed),
        ));
    }
    if plot.grasps.iter().any(|g| g.chosen) {
        items.push((
            plot.chosen_legend.clone(),
            Glyph::Line(style::LIMIT, 3, false),
        ));
    }
    if plot.grasps.iter().any(|g| !g.chosen) {
        items.push((
            "other grasp frames considered".into(),
            Glyph::Dot(OTHER_GRASP),
        ));
    }
    if plot.approach.is_some() {
        items.push(("approach point".into(), Glyph::Triangle(BLACK)));
    }
    if plot.start.is_some() {
        items.push((
            "start (view pose)".into(),
            Glyph::Triangle(style::SERIES[0]),
        ));
    }
    if plot.review.is_some() {
        items.push(("re-view circle".into(), Glyph::Line(REVIEW, 1, true)));
        items.push(("camera on the arc".into(), Glyph::Line(REVIEW, 3, false)));
    }
    let mut x = 14;
    for (label, glyph) in items {
        match glyph {
            Glyph::Line(c, w, false) => {
                area.draw(&PathElement::new([(x, y), (x + 22, y)], c.stroke_width(w)))?;
            }
            Glyph::Line(c, w, true) => {
                for k in 0..3 {
                    area.draw(&PathElement::new(
                        [(x + 8 * k, y), (x + 8 * k + 5, y)],
                        c.stroke_width(w),
                    ))?;
                }
            }
            Glyph::Triangle(c) => area.draw(&TriangleMarker::new((x + 11, y), 7, c.filled()))?,
            Glyph::Dot(c) => {
                area.draw(&PathElement::new([(x, y), (x + 22, y)], c.stroke_width(1)))?;
                area.draw(&Circle::new((x + 11, y), 3, c.filled()))?;
            }
        }
        area.draw(&Text::new(
            label.clone(),
            (x + 28, y),
            anchored(font(13), HPos::Left, VPos::Center),
        ))?;
        x += 44 + label.chars().count() as i32 * 7;
    }
    Ok(())
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    plot: &TcpPlot,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (header, body) = root.split_vertically(HEADER);
    header.draw(&Text::new(
        plot.title.clone(),
        (14, 8),
        anchored(bold(20), HPos::Left, VPos::Top),
    ))?;
    header.draw(&Text::new(
        format!(
            "TCP path in the {} frame (m), equal scale on both axes; grasp frames: a dot at the \
             grasp point, the approach axis (z) {:.0} mm back from it, the x axis {:.0} mm",
            plot.frame,
            APPROACH_LEN * 1e3,
            X_AXIS_LEN * 1e3
        ),
        (14, 36),
        anchored(font(13), HPos::Left, VPos::Top).color(&style::MUTED),
    ))?;
    legend(&header, plot, 70)?;
    let (left, right) = body.split_horizontally(WIDTH / 2);
    let bounds = |axis: usize| {
        plot.points()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p[axis]), b.max(p[axis]))
            })
    };
    let (bx, by, bz) = (bounds(0), bounds(1), bounds(2));
    for (area, (u, v), name) in [
        (&left, (0usize, 1usize), "top view (x-y)"),
        (&right, (0, 2), "side view (x-z)"),
    ] {
        let (ub, vb) = (bx, if v == 1 { by } else { bz });
        let (x_label, y_label) = (48u32, 72u32);
        let (w, h) = area.dim_in_pixel();
        let plot_px = (
            w.saturating_sub(y_label + 30).max(50),
            h.saturating_sub(x_label + 40).max(50),
        );
        let (ur, vr) = equal_scale(ub, vb, plot_px);
        let axis_name = ["x", "y", "z"];
        let mut chart = ChartBuilder::on(area)
            .caption(name, bold(17))
            .margin(10)
            .margin_right(20)
            .x_label_area_size(x_label)
            .y_label_area_size(y_label)
            .build_cartesian_2d(ur.0..ur.1, vr.0..vr.1)?;
        chart
            .configure_mesh()
            .light_line_style(style::GRID.mix(0.0))
            .bold_line_style(style::GRID)
            .label_style(font(13))
            .axis_desc_style(font(14))
            .x_desc(format!("{} (m)", axis_name[u]))
            .y_desc(format!("{} (m)", axis_name[v]))
            .x_label_formatter(&style::tick_formatter(ur.1 - ur.0))
            .y_label_formatter(&style::tick_formatter(vr.1 - vr.0))
            .draw()?;
        let pr = |p: &[f64; 3]| (p[u], p[v]);

        for e in &plot.bin_edges {
            chart.draw_series(LineSeries::new([pr(&e[0]), pr(&e[1])], BIN.stroke_width(1)))?;
        }
        if let Some(r) = &plot.review {
            chart.draw_series(DashedLineSeries::new(
                r.circle.iter().map(pr),
                5,
                4,
                REVIEW.stroke_width(1),
            ))?;
            chart.draw_series(LineSeries::new(
                r.camera_path.iter().map(pr),
                REVIEW.stroke_width(3),
            ))?;
            chart.draw_series([
                Cross::new(pr(&r.centre), 6, REVIEW.stroke_width(2)).into_dyn(),
                Text::new(
                    " look-at centre",
                    pr(&r.centre),
                    anchored(font(12), HPos::Left, VPos::Center),
                )
                .into_dyn(),
            ])?;
        }
        // Grasp axes under the path (the chosen approach axis is the approach → grasp path),
        // the others first so the chosen one is on top.
        let mut order: Vec<&GraspMark> = plot.grasps.iter().filter(|g| !g.chosen).collect();
        order.extend(plot.grasps.iter().filter(|g| g.chosen));
        for g in &order {
            let (colour, width) = grasp_style(g.chosen);
            let p = g.position;
            let tail = [
                p[0] - APPROACH_LEN * g.z_axis[0],
                p[1] - APPROACH_LEN * g.z_axis[1],
                p[2] - APPROACH_LEN * g.z_axis[2],
            ];
            let xa = [
                p[0] + X_AXIS_LEN * g.x_axis[0],
                p[1] + X_AXIS_LEN * g.x_axis[1],
                p[2] + X_AXIS_LEN * g.x_axis[2],
            ];
            chart.draw_series([
                PathElement::new([pr(&tail), pr(&p)], colour.stroke_width(width)),
                PathElement::new([pr(&p), pr(&xa)], colour.mix(0.6).stroke_width(width)),
            ])?;
        }
        for (i, piece) in plot.path.iter().enumerate() {
            let st = style::series_colour(i).stroke_width(2);
            if piece.dashed {
                chart.draw_series(DashedLineSeries::new(piece.points.iter().map(pr), 6, 5, st))?;
            } else {
                chart.draw_series(LineSeries::new(piece.points.iter().map(pr), st))?;
            }
        }
        for g in &order {
            let (colour, _) = grasp_style(g.chosen);
            let p = g.position;
            chart.draw_series(std::iter::once(Circle::new(
                pr(&p),
                if g.chosen { 5 } else { 3 },
                colour.filled(),
            )))?;
            if g.chosen || plot.grasps.len() <= 12 {
                chart.draw_series(std::iter::once(Text::new(
                    format!(" {}", g.label),
                    pr(&p),
                    anchored(
                        if g.chosen { bold(13) } else { font(11) },
                        HPos::Left,
                        VPos::Bottom,
                    )
                    .color(if g.chosen {
                        &style::LIMIT
                    } else {
                        &style::MUTED
                    }),
                )))?;
            }
        }
        let marker = |p: &[f64; 3], label: &str, colour: &'static RGBColor| {
            [
                TriangleMarker::new(pr(p), 7, colour.filled()).into_dyn(),
                Text::new(
                    format!("  {label}"),
                    pr(p),
                    anchored(bold(13), HPos::Left, VPos::Top).color(colour),
                )
                .into_dyn(),
            ]
        };
        if let Some(a) = &plot.approach {
            chart.draw_series(marker(a, "approach point", &BLACK))?;
        }
        if let Some(s) = &plot.start {
            chart.draw_series(marker(s, "start", &style::SERIES[0]))?;
        }
    }
    Ok(())
}
