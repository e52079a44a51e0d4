//! Pictures of plans and simulation runs: SVG plots (plotters, SVG backend) and a 3D replay.
//!
//! The plot inputs are plain data defined here ([`JointsPlot`], [`TcpPlot`], [`TrackingPlot`],
//! [`SimReportPlot`], [`ReplayScene`]); [`adapt`] builds them from plans, trajectories and the
//! cell, so the drawing code knows nothing of the planner.
//!
//! - [`joints`]: `joints.svg`, one row per joint: position, velocity and acceleration over time
//!   with the limits and the phases.
//! - [`tcp`]: `tcp.svg`, the TCP path from above (x-y) and from the side (x-z) with the bin,
//!   the grasp frames considered and the re-view circle.
//! - [`tracking`]: `tracking.svg`, position (mm) and orientation (deg) tracking error.
//! - [`report`]: `report.svg` of a simulation run.
//! - [`replay`]: a recording of the cell over time for the Rerun viewer (cargo feature `rerun`).

pub mod adapt;
pub mod joints;
pub mod replay;
pub mod report;
pub mod tcp;
pub mod tracking;

mod style;

pub use adapt::{
    joints_plot, plan_plots, replay_scene, tcp_plot, tracking_plot, CaptureInput, PlanPlots,
    PlotMotion, PLAN_PLOT_FILES,
};
pub use joints::{render_joints_svg, write_joints_svg, JointSeries, JointsPlot};
pub use replay::{
    write_replay_rrd, ReplayCamera, ReplayCapture, ReplayDepth, ReplayFrame, ReplayScene,
    ReplayShape, ShapeKind,
};
pub use report::{render_report_svg, write_report_svg, SimReportPlot};
pub use tcp::{render_tcp_svg, write_tcp_svg, GraspMark, PathPiece, ReviewCircleMark, TcpPlot};
pub use tracking::{render_tracking_svg, write_tracking_svg, TrackingPlot};

use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum VizError {
    #[error("{plot}: {what}: {reason}")]
    InvalidInput {
        plot: &'static str,
        what: String,
        reason: String,
    },
    #[error("{plot}: drawing failed: {message}")]
    Drawing { plot: &'static str, message: String },
    #[error("cannot write {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("replay: {0}")]
    Replay(String),
    #[error("this build has no Rerun support: rebuild with `cargo build --features rerun`")]
    RerunNotBuilt,
}

pub(crate) fn invalid(
    plot: &'static str,
    what: impl Into<String>,
    reason: impl Into<String>,
) -> VizError {
    VizError::InvalidInput {
        plot,
        what: what.into(),
        reason: reason.into(),
    }
}

pub(crate) fn drawing<E: std::fmt::Debug>(plot: &'static str) -> impl Fn(E) -> VizError {
    move |e| VizError::Drawing {
        plot,
        message: format!("{e:?}"),
    }
}

/// A named time span of a motion (s), for the bands and boundary marks of the time plots.
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseMark {
    /// What the motion does in the span, e.g. "view → approach".
    pub name: String,
    /// What is reached at its end, e.g. "grasp" (labels the boundary line).
    pub end_label: String,
    pub start: f64,
    pub end: f64,
}

pub(crate) fn write_svg(path: &Path, svg: &str) -> Result<(), VizError> {
    crate::files::write_atomic(path, svg.as_bytes()).map_err(|source| VizError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Every value finite, or the first that is not, by series and sample index.
pub(crate) fn check_finite(plot: &'static str, what: &str, values: &[f64]) -> Result<(), VizError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(k) => Err(invalid(
            plot,
            format!("{what}[{k}]"),
            format!("is not finite ({})", values[k]),
        )),
    }
}

pub(crate) fn check_phases(plot: &'static str, phases: &[PhaseMark]) -> Result<(), VizError> {
    for (i, p) in phases.iter().enumerate() {
        if !(p.start.is_finite() && p.end.is_finite() && p.start <= p.end) {
            return Err(invalid(
                plot,
                format!("phases[{i}] ({})", p.name),
                format!("needs finite start <= end, got [{}, {}]", p.start, p.end),
            ));
        }
    }
    Ok(())
}

/// Indices of the samples to draw: for each of `buckets` equal runs of samples, the first, the
/// smallest and the largest of `y` (in time order), and the last sample. Peaks and spikes stay
/// visible at any zoom the plot is drawn at, with a few points per pixel column.
pub fn decimate_min_max(y: &[f64], buckets: usize) -> Vec<usize> {
    let n = y.len();
    if n <= 3 * buckets.max(1) {
        return (0..n).collect();
    }
    let buckets = buckets.max(1);
    let mut out = Vec::with_capacity(3 * buckets + 1);
    for b in 0..buckets {
        let lo = b * n / buckets;
        let hi = ((b + 1) * n / buckets).max(lo + 1);
        let (mut imin, mut imax) = (lo, lo);
        for k in lo..hi {
            if y[k] < y[imin] {
                imin = k;
            }
            if y[k] > y[imax] {
                imax = k;
            }
        }
        let mut picks = [lo, imin, imax];
        picks.sort_unstable();
        for k in picks {
            if out.last() != Some(&k) {
                out.push(k);
            }
        }
    }
    if out.last() != Some(&(n - 1)) {
        out.push(n - 1);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_spikes_and_ends() {
        let mut y: Vec<f64> = (0..10_000).map(|k| (k as f64 * 1e-3).sin()).collect();
        y[4321] = 50.0;
        y[777] = -40.0;
        let idx = decimate_min_max(&y, 100);
        assert!(idx.len() <= 301);
        assert!(idx.contains(&4321) && idx.contains(&777));
        assert_eq!(idx[0], 0);
        assert_eq!(*idx.last().unwrap(), 9_999);
        assert!(idx.windows(2).all(|w| w[0] < w[1]), "in time order");
    }

    #[test]
    fn short_series_are_kept_whole() {
        let y = [1.0, 2.0, 3.0];
        assert_eq!(decimate_min_max(&y, 100), vec![0, 1, 2]);
    }
}
