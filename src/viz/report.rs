//! `report.svg` of a simulation run: success rate per episode, failures by cause, and the
//! distribution of cycle time per pick.

use super::style::{self, anchored, bold, font, short};
use super::{drawing, invalid, VizError};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use std::path::Path;

const PLOT: &str = "report.svg";

/// One episode's picks, numbered as in `report.json` (episode k runs with seed S + k).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EpisodeSuccess {
    pub episode: usize,
    pub attempts: usize,
    pub successes: usize,
}

impl EpisodeSuccess {
    /// Successes over attempts; None for an episode without attempts (it has no rate).
    pub fn rate(&self) -> Option<f64> {
        (self.attempts > 0).then(|| self.successes as f64 / self.attempts as f64)
    }
}

/// What a simulation run reports, as plain numbers.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SimReportPlot {
    /// Per episode, in the order drawn.
    pub episodes: Vec<EpisodeSuccess>,
    /// Failure causes and how often each occurred (each cause once).
    pub failures_by_cause: Vec<(String, usize)>,
    /// Cycle time of every successful pick (s).
    pub cycle_times_s: Vec<f64>,
}

impl SimReportPlot {
    /// The plot of a run's episodes, each with its number in `report.json`.
    pub fn from_episodes(episodes: &[(usize, &crate::sim::EpisodeReport)]) -> SimReportPlot {
        let mut causes: std::collections::BTreeMap<String, usize> = Default::default();
        for (_, r) in episodes {
            for (k, v) in &r.failures_by_cause {
                *causes.entry(k.clone()).or_insert(0) += v;
            }
        }
        SimReportPlot {
            episodes: episodes
                .iter()
                .map(|(k, r)| EpisodeSuccess {
                    episode: *k,
                    attempts: r.attempts,
                    successes: r.successes,
                })
                .collect(),
            failures_by_cause: causes.into_iter().collect(),
            cycle_times_s: episodes
                .iter()
                .flat_map(|(_, r)| r.attempts_detail.iter().filter(|a| a.success))
                .map(|a| a.cycle_time)
                .collect(),
        }
    }

    /// Successes over attempts, all episodes pooled (`total.success_rate` of `report.json`).
    pub fn success_rate(&self) -> Option<f64> {
        let attempts: usize = self.episodes.iter().map(|e| e.attempts).sum();
        let successes: usize = self.episodes.iter().map(|e| e.successes).sum();
        (attempts > 0).then(|| successes as f64 / attempts as f64)
    }

    /// The mean of the episodes' success rates, leaving out episodes without attempts
    /// (`total.mean_episode_success_rate`).
    pub fn mean_episode_success_rate(&self) -> Option<f64> {
        let rates: Vec<f64> = self.episodes.iter().filter_map(|e| e.rate()).collect();
        (!rates.is_empty()).then(|| mean(&rates))
    }

    pub fn validate(&self) -> Result<(), VizError> {
        for (k, e) in self.episodes.iter().enumerate() {
            if e.successes > e.attempts {
                return Err(invalid(
                    PLOT,
                    format!("episodes[{k}]"),
                    format!(
                        "{} successes in {} attempts: cannot succeed more often than tried",
                        e.successes, e.attempts
                    ),
                ));
            }
        }
        for (k, v) in self.cycle_times_s.iter().enumerate() {
            if !(v.is_finite() && *v >= 0.0) {
                return Err(invalid(
                    PLOT,
                    format!("cycle_times_s[{k}]"),
                    format!("must be a finite time >= 0, got {v}"),
                ));
            }
        }
        for (k, (cause, _)) in self.failures_by_cause.iter().enumerate() {
            if cause.trim().is_empty() {
                return Err(invalid(
                    PLOT,
                    format!("failures_by_cause[{k}]"),
                    "empty cause",
                ));
            }
            if let Some(j) = self.failures_by_cause[..k]
                .iter()
                .position(|(c, _)| c == cause)
            {
                return Err(invalid(
                    PLOT,
                    format!("failures_by_cause[{k}]"),
                    format!("cause '{cause}' is listed again (first at {j}); sum the counts"),
                ));
            }
        }
        Ok(())
    }
}

const WIDTH: u32 = 1500;
const HEIGHT: u32 = 920;

pub fn render_report_svg(plot: &SimReportPlot) -> Result<String, VizError> {
    plot.validate()?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, HEIGHT)).into_drawing_area();
        draw(&root, plot).map_err(drawing(PLOT))?;
        root.present().map_err(drawing(PLOT))?;
    }
    Ok(svg)
}

/// Writes `report.svg` (or any path) for a simulation run.
pub fn write_report_svg(path: &Path, plot: &SimReportPlot) -> Result<(), VizError> {
    super::write_svg(path, &render_report_svg(plot)?)
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Linear-interpolated quantile of sorted data.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let x = q * (sorted.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x - x.floor());
    if i + 1 < sorted.len() {
        sorted[i] * (1.0 - f) + sorted[i + 1] * f
    } else {
        sorted[i]
    }
}

/// Histogram bins: Freedman–Diaconis width, 5 to 40 bins, edges on round numbers of it.
pub(crate) fn histogram(values: &[f64]) -> (f64, f64, Vec<usize>) {
    let mut s = values.to_vec();
    s.sort_by(f64::total_cmp);
    let (lo, hi) = (s[0], s[s.len() - 1]);
    if hi - lo < 1e-9 {
        let w = (lo.abs() * 0.05).max(0.01);
        return (lo - 0.5 * w, w, vec![s.len()]);
    }
    let iqr = quantile(&s, 0.75) - quantile(&s, 0.25);
    let fd = 2.0 * iqr / (s.len() as f64).cbrt();
    let span = hi - lo;
    let mut width = if fd > 0.0 { fd } else { span / 10.0 };
    width = width.clamp(span / 40.0, span / 5.0);
    // Round the width to 1, 2 or 5 times a power of ten so the edges read well, stepping to
    // the next nice width while that leaves fewer than 5 or more than 40 bins.
    let nice = |w: f64, dir: i32| -> f64 {
        let p = 10f64.powf(w.log10().floor());
        let m = [1.0, 2.0, 5.0, 10.0];
        let k = m.iter().position(|x| w / p <= x * 1.0000001).unwrap_or(3) as i32 + dir;
        match k {
            -1 => 0.5 * p,
            4 => 20.0 * p,
            k => m[k as usize] * p,
        }
    };
    width = nice(width, 0);
    let bins_for = |w: f64| {
        let start = (lo / w).floor() * w;
        (start, ((hi - start) / w).floor() as usize + 1)
    };
    for _ in 0..8 {
        let (_, bins) = bins_for(width);
        if bins < 5 {
            width = nice(width * 0.999, -1);
        } else if bins > 40 {
            width = nice(width * 1.001, 1);
        } else {
            break;
        }
    }
    let (start, bins) = bins_for(width);
    let mut counts = vec![0usize; bins];
    for v in &s {
        let b = (((v - start) / width).floor() as usize).min(bins - 1);
        counts[b] += 1;
    }
    (start, width, counts)
}

fn no_data<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    text: &str,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, h) = area.dim_in_pixel();
    area.draw(&Text::new(
        title.to_string(),
        (w as i32 / 2, 10),
        anchored(bold(17), HPos::Center, VPos::Top),
    ))?;
    area.draw(&Text::new(
        text.to_string(),
        (w as i32 / 2, h as i32 / 2),
        anchored(font(16), HPos::Center, VPos::Center).color(&style::MUTED),
    ))?;
    Ok(())
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    plot: &SimReportPlot,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (header, body) = root.split_vertically(50);
    let episodes = plot.episodes.len();
    let attempts: usize = plot.episodes.iter().map(|e| e.attempts).sum();
    let failures: usize = plot.failures_by_cause.iter().map(|(_, n)| n).sum();
    // The same numbers as report.json's total: the pooled rate and the per-episode mean, the
    // latter over the episodes with attempts only.
    let mut title = format!(
        "simulation report: {episodes} episode(s), {attempts} attempt(s), {} placed, \
         {failures} failure(s)",
        plot.cycle_times_s.len()
    );
    if let Some(r) = plot.success_rate() {
        title.push_str(&format!(", success {:.1} %", 100.0 * r));
    }
    if let Some(m) = plot.mean_episode_success_rate() {
        title.push_str(&format!(", mean per episode {:.1} %", 100.0 * m));
    }
    let idle = plot.episodes.iter().filter(|e| e.attempts == 0).count();
    if idle > 0 {
        title.push_str(&format!(" ({idle} without attempts)"));
    }
    header.draw(&Text::new(
        title,
        (14, 12),
        anchored(bold(20), HPos::Left, VPos::Top),
    ))?;
    let (top, bottom) = body.split_vertically(400);
    let (left, right) = bottom.split_horizontally(WIDTH / 2);
    success_panel(&top, &plot.episodes)?;
    failures_panel(&left, &plot.failures_by_cause)?;
    cycle_panel(&right, &plot.cycle_times_s)?;
    Ok(())
}

fn success_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    episodes: &[EpisodeSuccess],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let title = "success rate per episode (%)";
    if episodes.is_empty() {
        return no_data(area, title, "no episodes");
    }
    let n = episodes.len() as f64;
    // Bars at positions 0..n, labelled with the episodes' own numbers (those of report.json).
    let mut chart = ChartBuilder::on(area)
        .caption(title, bold(17))
        .margin(10)
        .margin_right(24)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..n - 0.5, 0.0..105.0)?;
    chart
        .configure_mesh()
        .light_line_style(style::GRID.mix(0.0))
        .bold_line_style(style::GRID)
        .label_style(font(13))
        .axis_desc_style(font(14))
        .x_labels(episodes.len().min(20))
        .x_label_formatter(&|x| {
            let i = x.round();
            match episodes.get(i as usize) {
                Some(e) if (x - i).abs() < 1e-9 && i >= 0.0 => format!("{}", e.episode),
                _ => String::new(),
            }
        })
        .x_desc("episode")
        .y_desc("picks succeeded (%)")
        .y_label_formatter(&style::tick_formatter(105.0))
        .draw()?;
    let c = style::series_colour(0);
    let half = if episodes.len() <= 60 { 0.35 } else { 0.5 };
    chart.draw_series(episodes.iter().enumerate().map(|(k, e)| {
        let x = k as f64;
        let (top, colour) = match e.rate() {
            Some(r) if r < 1.0 => (100.0 * r, style::LIMIT.mix(0.8)),
            Some(r) => (100.0 * r, c.mix(0.8)),
            // No attempts, no rate: a pale full-height bar, not a 0 % one.
            None => (100.0, style::MUTED.mix(0.15)),
        };
        Rectangle::new([(x - half, 0.0), (x + half, top)], colour.filled())
    }))?;
    // A bar of height zero is invisible, and a pale one needs its reason: say them.
    let few = episodes.len() <= 20;
    chart.draw_series(episodes.iter().enumerate().filter_map(|(k, e)| {
        let (text, colour) = match e.rate() {
            Some(0.0) => ("0 %", &style::LIMIT),
            None if few => ("no attempts", &style::MUTED),
            _ => return None,
        };
        Some(Text::new(
            text,
            (k as f64, 0.0),
            anchored(bold(12), HPos::Center, VPos::Bottom).color(colour),
        ))
    }))?;
    let rates: Vec<f64> = episodes.iter().filter_map(|e| e.rate()).collect();
    if !rates.is_empty() {
        let m = 100.0 * mean(&rates);
        chart.draw_series(DashedLineSeries::new(
            [(-0.5, m), (n - 0.5, m)],
            8,
            5,
            RGBColor(0, 0, 0).stroke_width(2),
        ))?;
        chart.draw_series(std::iter::once(Text::new(
            format!("mean {m:.1} %"),
            (n - 0.5, m),
            anchored(bold(13), HPos::Right, VPos::Bottom),
        )))?;
    }
    let pa = chart.plotting_area().strip_coord_spec();
    pa.draw(&Text::new(
        "blue: every pick succeeded · red: at least one failed · grey: no attempts (left out \
         of the mean)",
        (6, 4),
        anchored(font(12), HPos::Left, VPos::Top).color(&style::MUTED),
    ))?;
    Ok(())
}

fn failures_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    causes: &[(String, usize)],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let title = "failures by cause (count)";
    if causes.is_empty() {
        return no_data(area, title, "no failures");
    }
    let mut sorted: Vec<&(String, usize)> = causes.iter().collect();
    sorted.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    let names: Vec<String> = sorted
        .iter()
        .map(|(c, _)| {
            if c.chars().count() > 42 {
                format!("{}…", c.chars().take(41).collect::<String>())
            } else {
                c.clone()
            }
        })
        .collect();
    let label_px = names.iter().map(|s| s.chars().count()).max().unwrap_or(0) as u32 * 7 + 20;
    let max = sorted[0].1.max(1) as f64;
    let n = sorted.len();
    let mut chart = ChartBuilder::on(area)
        .caption(title, bold(17))
        .margin(10)
        .margin_right(24)
        .x_label_area_size(44)
        .y_label_area_size(label_px.clamp(60, 330))
        .build_cartesian_2d(0.0..max * 1.15, (0..n - 1).into_segmented())?;
    chart
        .configure_mesh()
        .light_line_style(style::GRID.mix(0.0))
        .bold_line_style(style::GRID)
        .disable_y_mesh()
        .label_style(font(13))
        .axis_desc_style(font(14))
        .x_desc("failures")
        .x_label_formatter(&|x| {
            if (x - x.round()).abs() < 1e-9 {
                format!("{}", x.round() as i64)
            } else {
                String::new()
            }
        })
        // The mesh's own labels of a segmented axis skip a lone segment (one cause drew a bar
        // without its name): the names are drawn beside their rows below instead.
        .y_label_formatter(&|_| String::new())
        .draw()?;
    let (x0, y0) = area.get_base_pixel();
    for (k, name) in names.iter().enumerate() {
        let (x, y) = chart.backend_coord(&(0.0, SegmentValue::CenterOf(n - 1 - k)));
        area.draw(&Text::new(
            name.clone(),
            (x - x0 - 8, y - y0),
            anchored(font(13), HPos::Right, VPos::Center),
        ))?;
    }
    // The most frequent cause at the top.
    chart.draw_series(sorted.iter().enumerate().map(|(k, (_, count))| {
        let row = n - 1 - k;
        let mut r = Rectangle::new(
            [
                (0.0, SegmentValue::Exact(row)),
                (*count as f64, SegmentValue::Exact(row + 1)),
            ],
            style::LIMIT.mix(0.75).filled(),
        );
        r.set_margin(6, 6, 0, 0);
        r
    }))?;
    chart.draw_series(sorted.iter().enumerate().map(|(k, (_, count))| {
        Text::new(
            format!(" {count}"),
            (*count as f64, SegmentValue::CenterOf(n - 1 - k)),
            anchored(bold(13), HPos::Left, VPos::Center),
        )
    }))?;
    Ok(())
}

fn cycle_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    times: &[f64],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let title = "cycle time per pick";
    if times.is_empty() {
        return no_data(area, title, "no completed picks");
    }
    let (start, width, counts) = histogram(times);
    let end = start + width * counts.len() as f64;
    let top = *counts.iter().max().unwrap_or(&1) as f64;
    let mut chart = ChartBuilder::on(area)
        .caption(title, bold(17))
        .margin(10)
        .margin_right(24)
        .x_label_area_size(44)
        .y_label_area_size(60)
        .build_cartesian_2d(start - 0.5 * width..end + 0.5 * width, 0.0..top * 1.2)?;
    chart
        .configure_mesh()
        .light_line_style(style::GRID.mix(0.0))
        .bold_line_style(style::GRID)
        .label_style(font(13))
        .axis_desc_style(font(14))
        .x_desc("cycle time per pick (s)")
        .y_desc("picks")
        .x_label_formatter(&|x| short(*x))
        .y_label_formatter(&|y| {
            if (y - y.round()).abs() < 1e-9 {
                format!("{}", y.round() as i64)
            } else {
                String::new()
            }
        })
        .draw()?;
    let c = style::series_colour(0);
    chart.draw_series(
        counts
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .map(|(b, n)| {
                let x0 = start + width * b as f64;
                Rectangle::new([(x0, 0.0), (x0 + width, *n as f64)], c.mix(0.75).filled())
            }),
    )?;
    chart.draw_series(
        counts
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .map(|(b, n)| {
                let x0 = start + width * b as f64;
                Rectangle::new([(x0, 0.0), (x0 + width, *n as f64)], WHITE.stroke_width(1))
            }),
    )?;
    let mut sorted = times.to_vec();
    sorted.sort_by(f64::total_cmp);
    let median = quantile(&sorted, 0.5);
    let m = mean(times);
    // The two labels on separate lines (18 px apart): median and mean are often within a
    // label's width of each other, and equal for one value.
    let (_, h) = chart.plotting_area().dim_in_pixel();
    let line = top * 1.2 * 18.0 / f64::from(h.max(1));
    let (left, right) = if median <= m {
        (HPos::Right, HPos::Left)
    } else {
        (HPos::Left, HPos::Right)
    };
    for (x, label, anchor, row) in [(median, "median", left, 0.0), (m, "mean", right, 1.0)] {
        chart.draw_series(DashedLineSeries::new(
            [(x, 0.0), (x, top * 1.2)],
            6,
            4,
            RGBColor(0, 0, 0).stroke_width(2),
        ))?;
        chart.draw_series(std::iter::once(Text::new(
            format!(" {label} {} s ", short(x)),
            (x, top * 1.17 - row * line),
            anchored(bold(13), anchor, VPos::Top),
        )))?;
    }
    let pa = chart.plotting_area().strip_coord_spec();
    let (w, _) = pa.dim_in_pixel();
    pa.draw(&Text::new(
        format!(
            "n = {}, min {} s, max {} s, bin {} s",
            times.len(),
            short(sorted[0]),
            short(sorted[sorted.len() - 1]),
            short(width)
        ),
        (w as i32 - 6, 24),
        anchored(font(12), HPos::Right, VPos::Top).color(&style::MUTED),
    ))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_counts_every_value_once() {
        let v: Vec<f64> = (0..200).map(|k| 3.0 + (k as f64 * 0.37).sin()).collect();
        let (start, width, counts) = histogram(&v);
        assert_eq!(counts.iter().sum::<usize>(), v.len());
        assert!((5..=41).contains(&counts.len()), "{} bins", counts.len());
        assert!(start <= 2.0 && start + width * counts.len() as f64 >= 4.0);
    }

    #[test]
    fn histogram_of_equal_values_is_one_bin() {
        let (_, _, counts) = histogram(&[2.5, 2.5, 2.5]);
        assert_eq!(counts, vec![3]);
    }

    #[test]
    fn bad_input_is_named() {
        let p = SimReportPlot {
            episodes: vec![
                EpisodeSuccess::default(),
                EpisodeSuccess {
                    episode: 1,
                    attempts: 1,
                    successes: 2,
                },
            ],
            ..Default::default()
        };
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("episodes[1]"), "{e}");
        let p = SimReportPlot {
            failures_by_cause: vec![("slip".into(), 1), ("slip".into(), 2)],
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("'slip'"));
    }
}
