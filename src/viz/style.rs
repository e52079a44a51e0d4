//! Colours, fonts and the pieces every time plot shares (phase bands, limit lines, ranges).

use super::PhaseMark;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

pub type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Series colours (a qualitative palette without red, which marks limits and failures).
pub const SERIES: [RGBColor; 9] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
    RGBColor(188, 189, 34),
    RGBColor(127, 127, 127),
];

pub const LIMIT: RGBColor = RGBColor(214, 39, 40);
pub const GRID: RGBColor = RGBColor(225, 225, 225);
pub const TEXT: RGBColor = RGBColor(40, 40, 40);
pub const MUTED: RGBColor = RGBColor(110, 110, 110);

/// Background bands of the phases (light, distinguishable, in time order).
pub const PHASE_BANDS: [RGBColor; 6] = [
    RGBColor(222, 235, 247),
    RGBColor(254, 230, 206),
    RGBColor(229, 245, 224),
    RGBColor(239, 237, 245),
    RGBColor(255, 247, 188),
    RGBColor(240, 240, 240),
];

pub fn series_colour(i: usize) -> RGBColor {
    SERIES[i % SERIES.len()]
}

pub fn phase_colour(i: usize) -> RGBColor {
    PHASE_BANDS[i % PHASE_BANDS.len()]
}

pub fn font(size: u32) -> TextStyle<'static> {
    ("sans-serif", size).into_font().color(&TEXT)
}

pub fn bold(size: u32) -> TextStyle<'static> {
    ("sans-serif", size)
        .into_font()
        .style(FontStyle::Bold)
        .color(&TEXT)
}

pub fn anchored(style: TextStyle<'static>, h: HPos, v: VPos) -> TextStyle<'static> {
    style.pos(Pos::new(h, v))
}

/// Data range padded by `pad` of its span on both sides, at least `min_span` wide.
pub fn padded(lo: f64, hi: f64, min_span: f64, pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (lo, hi);
    if hi - lo < min_span {
        let mid = 0.5 * (lo + hi);
        lo = mid - 0.5 * min_span;
        hi = mid + 0.5 * min_span;
    }
    let p = (hi - lo) * pad;
    (lo - p, hi + p)
}

/// The y range of a series and which of its limits are drawn inside it: a limit is brought into
/// view when that at most quadruples the span (so the motion itself stays readable); the
/// others are named at the panel edge instead.
pub struct LimitedRange {
    pub lo: f64,
    pub hi: f64,
    pub shown: Vec<f64>,
    pub off_scale: Vec<f64>,
}

pub fn range_with_limits(values: &[f64], limits: &[f64], min_span: f64) -> LimitedRange {
    let (dmin, dmax) = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let (dmin, dmax) = if dmin.is_finite() {
        (dmin, dmax)
    } else {
        (0.0, 0.0)
    };
    let span = (dmax - dmin).max(min_span);
    let (mut lo, mut hi) = (dmin, dmax);
    let mut shown = Vec::new();
    let mut off_scale = Vec::new();
    let mut sorted: Vec<f64> = limits.iter().copied().filter(|l| l.is_finite()).collect();
    // Nearest limits first, so that a far one does not crowd out a near one.
    sorted.sort_by(|a, b| {
        let da = (a - a.clamp(dmin, dmax)).abs();
        let db = (b - b.clamp(dmin, dmax)).abs();
        da.total_cmp(&db)
    });
    for l in sorted {
        let (nlo, nhi) = (lo.min(l), hi.max(l));
        if nhi - nlo <= 4.0 * span {
            lo = nlo;
            hi = nhi;
            shown.push(l);
        } else {
            off_scale.push(l);
        }
    }
    let (lo, hi) = padded(lo, hi, min_span, 0.08);
    LimitedRange {
        lo,
        hi,
        shown,
        off_scale,
    }
}

/// Shaded phase spans, and a dashed line at each boundary labelled with what is reached there
/// (labels only when `labels`).
pub fn draw_phases<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    phases: &[PhaseMark],
    (lo, hi): (f64, f64),
    labels: bool,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart.draw_series(
        phases
            .iter()
            .enumerate()
            .map(|(i, p)| Rectangle::new([(p.start, lo), (p.end, hi)], phase_colour(i).filled())),
    )?;
    let Some(last) = phases.len().checked_sub(1) else {
        return Ok(());
    };
    for p in &phases[..last] {
        chart.draw_series(DashedLineSeries::new(
            [(p.end, lo), (p.end, hi)],
            4,
            3,
            MUTED.stroke_width(1),
        ))?;
        if labels {
            chart.draw_series(std::iter::once(Text::new(
                format!(" {}", p.end_label),
                (p.end, hi),
                anchored(font(12), HPos::Left, VPos::Top).color(&MUTED),
            )))?;
        }
    }
    Ok(())
}

/// A dashed red horizontal line at `y` across [x0, x1].
pub fn draw_limit_line<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    y: f64,
    (x0, x1): (f64, f64),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart.draw_series(DashedLineSeries::new(
        [(x0, y), (x1, y)],
        6,
        4,
        LIMIT.stroke_width(1),
    ))?;
    Ok(())
}

/// The legend of the phase bands, one swatch and name each, from `x` along a header row.
pub fn draw_phase_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    phases: &[PhaseMark],
    (x, y): (i32, i32),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let mut x = x;
    area.draw(&Text::new(
        "phases:",
        (x, y),
        anchored(font(14), HPos::Left, VPos::Center),
    ))?;
    x += 62;
    for (i, p) in phases.iter().enumerate() {
        area.draw(&Rectangle::new(
            [(x, y - 7), (x + 22, y + 7)],
            phase_colour(i).filled(),
        ))?;
        area.draw(&Rectangle::new(
            [(x, y - 7), (x + 22, y + 7)],
            MUTED.stroke_width(1),
        ))?;
        let label = format!("{} ({:.2}–{:.2} s)", p.name, p.start, p.end);
        area.draw(&Text::new(
            label.clone(),
            (x + 28, y),
            anchored(font(14), HPos::Left, VPos::Center),
        ))?;
        x += 40 + (label.chars().count() as i32) * 7;
    }
    Ok(())
}

/// Tick labels for an axis spanning `span`: as many decimals as its finest likely tick step
/// (plotters puts up to about a dozen ticks on an axis) needs, and a plain "0" for round-off
/// next to zero.
pub fn tick_formatter(span: f64) -> impl Fn(&f64) -> String {
    let step = (span / 12.0).abs().max(1e-300);
    let decimals = (-step.log10()).ceil().max(0.0) as usize;
    move |v: &f64| {
        if v.abs() < step * 1e-6 {
            "0".into()
        } else if decimals > 6 {
            format!("{v:.1e}")
        } else {
            format!("{v:.decimals$}")
        }
    }
}

/// Title of a panel at its top left and a note at its top right, in the band the chart leaves
/// free with `margin_top(PANEL_TITLE)`.
pub const PANEL_TITLE: u32 = 24;

pub fn panel_title<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    (title, colour): (&str, &RGBColor),
    x_title: i32,
    (note, note_colour): (&str, &RGBColor),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, _) = area.dim_in_pixel();
    area.draw(&Text::new(
        title.to_string(),
        (x_title, 4),
        anchored(bold(15), HPos::Left, VPos::Top).color(colour),
    ))?;
    area.draw(&Text::new(
        note.to_string(),
        (w as i32 - 16, 6),
        anchored(font(12), HPos::Right, VPos::Top).color(note_colour),
    ))?;
    Ok(())
}

/// "1.23" with as many decimals as the magnitude wants (3 significant digits).
pub fn short(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 1.0 {
        format!("{v:.2}")
    } else if a >= 1e-3 {
        format!("{v:.3}")
    } else {
        format!("{v:.2e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_tell_ticks_apart() {
        let f = tick_formatter(0.7);
        assert_eq!(
            (f(&0.25), f(&0.3)),
            ("0.25".to_string(), "0.30".to_string())
        );
        assert_eq!(tick_formatter(105.0)(&40.0), "40");
        assert_eq!(tick_formatter(0.4)(&2.78e-17), "0");
        assert_eq!(tick_formatter(0.0044)(&0.0035), "0.0035");
    }

    #[test]
    fn far_limits_stay_off_scale() {
        let r = range_with_limits(&[-0.1, 0.3], &[-3.0, 3.0], 0.2);
        assert!(r.shown.is_empty() && r.off_scale.len() == 2);
        assert!(r.lo < -0.1 && r.hi > 0.3 && r.hi < 0.4);
        let r = range_with_limits(&[-1.0, 1.2], &[-1.5, 1.5], 0.05);
        assert_eq!(r.shown.len(), 2);
        assert!(r.lo < -1.5 && r.hi > 1.5);
    }
}
