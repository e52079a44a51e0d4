//! From the planner's and the cell's types to the plain plot data of this module. The only
//! place in `viz` that knows about plans.

use super::joints::{JointSeries, JointsPlot};
use super::replay::{
    ReplayCamera, ReplayCapture, ReplayDepth, ReplayFrame, ReplayScene, ReplayShape,
};
use super::tcp::{GraspMark, PathPiece, ReviewCircleMark, TcpPlot};
use super::tracking::TrackingPlot;
use super::{PhaseMark, VizError};
use crate::cell::{collision_scene, Cell, PickMotion, PickPlan};
use crate::collision::CameraBody;
use crate::kinematics::{base_T_link_at, forward_kinematics, Data};
use crate::model::{RobotModel, ShapeGeometry};
use crate::perception::{CameraMount, DepthImage, PerceptionInput, PinholeCamera};
use crate::spatial::{pose_to_xyz_xyzw, Pose};
use crate::trajectory::{CartesianPath, GraspPlan, Phase, PhaseSpan, ReviewPlan, Trajectory};
use nalgebra::{Point3, Vector3};
use std::path::{Path, PathBuf};

/// File names `pickcell plan --out DIR` writes the plots under.
pub const JOINTS_SVG: &str = "joints.svg";
pub const TCP_SVG: &str = "tcp.svg";
pub const TRACKING_SVG: &str = "tracking.svg";
pub const PLAN_PLOT_FILES: [&str; 3] = [JOINTS_SVG, TCP_SVG, TRACKING_SVG];

fn phase_words(p: Phase) -> (&'static str, &'static str) {
    match p {
        Phase::ViewToApproach => ("view → approach", "approach"),
        Phase::ApproachToGrasp => ("approach → grasp", "grasp"),
        Phase::Lift => ("lift", "lifted"),
        Phase::ToPlace => ("to place", "place"),
        Phase::ToView => ("back to view", "view"),
        Phase::ReviewArc => ("re-view arc", "new view"),
    }
}

/// Phase spans as plot marks, cut to the sampled time (a failed plan stops early).
pub fn phase_marks(phases: &[PhaseSpan], t_end: Option<f64>) -> Vec<PhaseMark> {
    phases
        .iter()
        .filter(|p| t_end.is_none_or(|t| p.start < t || p.start == 0.0))
        .map(|p| {
            let (name, end_label) = phase_words(p.phase);
            PhaseMark {
                name: name.into(),
                end_label: end_label.into(),
                start: p.start,
                end: t_end.map_or(p.end, |t| p.end.min(t)),
            }
        })
        .collect()
}

pub fn joints_plot(
    title: &str,
    model: &RobotModel,
    traj: &Trajectory,
    phases: &[PhaseSpan],
) -> JointsPlot {
    let n = traj.dof;
    let column =
        |v: &[f64], i: usize| -> Vec<f64> { (0..traj.len()).map(|k| v[k * n + i]).collect() };
    JointsPlot {
        title: title.to_string(),
        t: traj.t.clone(),
        joints: (0..n)
            .map(|i| {
                let l = &model.limits[i];
                JointSeries {
                    name: model.joint_names[i].clone(),
                    unit: if model.kinds[i].is_rotational() {
                        "rad"
                    } else {
                        "m"
                    }
                    .into(),
                    position: column(&traj.q, i),
                    velocity: column(&traj.qdot, i),
                    acceleration: column(&traj.qddot, i),
                    lower: l.lower,
                    upper: l.upper,
                    velocity_limit: l.velocity,
                    acceleration_limit: l.acceleration,
                }
            })
            .collect(),
        phases: phase_marks(phases, traj.t.last().copied()),
    }
}

pub fn tracking_plot(
    title: &str,
    traj: &Trajectory,
    phases: &[PhaseSpan],
    max_position_error: Option<f64>,
    max_orientation_error: Option<f64>,
) -> TrackingPlot {
    TrackingPlot {
        title: title.to_string(),
        t: traj.t.clone(),
        position_error: traj.position_error.clone(),
        orientation_error: traj.orientation_error.clone(),
        max_position_error,
        max_orientation_error,
        phases: phase_marks(phases, traj.t.last().copied()),
    }
}

fn v3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// The reached TCP positions split into runs of one phase (each run starts where the previous
/// one ended, so the path is unbroken), at most `max_points` per run.
fn path_pieces(traj: &Trajectory, max_points: usize) -> Vec<PathPiece> {
    let mut pieces: Vec<PathPiece> = Vec::new();
    let mut k = 0;
    while k < traj.len() {
        let phase = traj.phase[k];
        let end = (k..traj.len())
            .find(|&j| traj.phase[j] != phase)
            .unwrap_or(traj.len());
        let from = k.saturating_sub(1);
        let step = ((end - from) / max_points.max(1)).max(1);
        let mut points: Vec<[f64; 3]> = (from..end)
            .step_by(step)
            .map(|j| v3(&traj.reached[j].translation.vector))
            .collect();
        points.push(v3(&traj.reached[end - 1].translation.vector));
        pieces.push(PathPiece {
            phase: phase_words(phase).0.into(),
            points,
            dashed: matches!(phase, Phase::Lift | Phase::ToView),
        });
        k = end;
    }
    pieces
}

/// The 24 edges of the bin's outer hull and inner cavity, in the base frame.
pub fn bin_edges(cell: &Cell) -> Vec<[[f64; 3]; 2]> {
    let b = &cell.config.bin;
    let base_T_bin = cell.base_T_bin();
    let (hx, hy) = (0.5 * b.inner_size[0], 0.5 * b.inner_size[1]);
    let t = b.wall_thickness;
    let mut edges = Vec::with_capacity(24);
    for (lo, hi) in [
        (
            [-hx - t, -hy - t, -b.floor_thickness],
            [hx + t, hy + t, b.height],
        ),
        ([-hx, -hy, 0.0], [hx, hy, b.height]),
    ] {
        let corner = |i: usize| {
            let p = Point3::new(
                if i & 1 == 0 { lo[0] } else { hi[0] },
                if i & 2 == 0 { lo[1] } else { hi[1] },
                if i & 4 == 0 { lo[2] } else { hi[2] },
            );
            v3(&(base_T_bin * p).coords)
        };
        for i in 0..8usize {
            for bit in [1usize, 2, 4] {
                if i & bit == 0 {
                    edges.push([corner(i), corner(i | bit)]);
                }
            }
        }
    }
    edges
}

fn grasp_mark(label: String, base_T_grasp: &Pose, chosen: bool) -> GraspMark {
    GraspMark {
        label,
        position: v3(&base_T_grasp.translation.vector),
        z_axis: v3(&(base_T_grasp.rotation * Vector3::z())),
        x_axis: v3(&(base_T_grasp.rotation * Vector3::x())),
        chosen,
    }
}

/// The re-view circle through the camera's end position, about the cell's up axis through the
/// centre, and the camera's planned arc.
fn review_mark(cell: &Cell, plan: &ReviewPlan, centre: &Vector3<f64>) -> ReviewCircleMark {
    let path = &plan.path;
    let d = path.duration();
    let camera_path: Vec<[f64; 3]> = (0..=120)
        .map(|i| v3(&path.camera_pose_at(d * i as f64 / 120.0).translation.vector))
        .collect();
    let axis = cell.up_base().normalize();
    let end = path.camera_pose_at(d).translation.vector;
    let o = centre + axis * (end - centre).dot(&axis);
    let r = end - o;
    let radius = r.norm();
    let u = if radius > 1e-9 {
        r / radius
    } else {
        axis.cross(&Vector3::x()).normalize()
    };
    let v = axis.cross(&u);
    let circle = (0..=180)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / 180.0;
            v3(&(o + radius * (a.cos() * u + a.sin() * v)))
        })
        .collect();
    ReviewCircleMark {
        centre: v3(centre),
        circle,
        camera_path,
    }
}

/// The motion a plan's plots show.
pub enum PlotMotion<'a> {
    Grasp {
        plan: &'a GraspPlan,
        /// Index into the candidates of the pick, when it is one of them.
        candidate: Option<usize>,
        label: String,
        failed: bool,
    },
    Review {
        plan: &'a ReviewPlan,
    },
}

/// The three plots of a plan (joints and tracking need samples).
pub struct PlanPlots {
    pub joints: Option<JointsPlot>,
    pub tcp: TcpPlot,
    pub tracking: Option<TrackingPlot>,
}

impl PlanPlots {
    /// Writes the plots into `dir`, returning the paths written.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, VizError> {
        let mut written = Vec::new();
        if let Some(j) = &self.joints {
            let p = dir.join(JOINTS_SVG);
            super::write_joints_svg(&p, j)?;
            written.push(p);
        }
        let p = dir.join(TCP_SVG);
        super::write_tcp_svg(&p, &self.tcp)?;
        written.push(p);
        if let Some(t) = &self.tracking {
            let p = dir.join(TRACKING_SVG);
            super::write_tracking_svg(&p, t)?;
            written.push(p);
        }
        Ok(written)
    }
}

/// What to plot for a pick: the chosen motion, or the last one tried when none planned. `None`
/// when no motion was planned at all (nothing to grasp).
pub fn plot_motion(pick: &PickPlan) -> Option<PlotMotion<'_>> {
    let g = &pick.grasps;
    let name = |i: usize| {
        let c = &g.candidates[i];
        format!("#{} obj {} {}", i + 1, c.object_id, c.grasp_name)
    };
    match &pick.motion {
        PickMotion::Grasp {
            candidate,
            variant,
            plan,
            ..
        } => Some(PlotMotion::Grasp {
            plan,
            candidate: Some(*candidate),
            label: format!("{} ({variant})", name(*candidate)),
            failed: false,
        }),
        PickMotion::Review { plan, .. } => Some(PlotMotion::Review { plan }),
        PickMotion::None => pick.last_failure.as_ref().map(|plan| {
            // The flipped variant shares the candidate's position.
            let p = plan.path.base_T_grasp.translation.vector;
            let candidate = g
                .candidates
                .iter()
                .position(|c| (c.base_T_grasp.translation.vector - p).norm() < 1e-9);
            PlotMotion::Grasp {
                plan,
                candidate,
                label: pick
                    .tried
                    .last()
                    .map(|t| format!("obj {} {}", t.object_id, t.grasp))
                    .unwrap_or_else(|| "last grasp tried".into()),
                failed: true,
            }
        }),
    }
}

/// The plots of a pick as `pickcell plan` planned it.
pub fn plan_plots(cell: &Cell, pick: &PickPlan) -> Option<PlanPlots> {
    let motion = plot_motion(pick)?;
    let head = format!("{} · {}", cell.config.name, cell.robot.name);
    let (traj, phases, title, settings) = match &motion {
        PlotMotion::Grasp {
            plan,
            label,
            failed,
            ..
        } => (
            &plan.result.samples,
            plan.path.phases(),
            if *failed {
                format!(
                    "{head} · NO PLAN; last tried {label}: {}",
                    plan.result.status.describe()
                )
            } else {
                format!(
                    "{head} · grasp {label}: {}, {:.2} s",
                    plan.result.status.describe(),
                    plan.path.duration()
                )
            },
            &plan.settings,
        ),
        PlotMotion::Review { plan } => (
            &plan.result.samples,
            plan.path.phases(),
            format!(
                "{head} · re-view circle: {}, {:.2} s",
                plan.result.status.describe(),
                plan.path.duration()
            ),
            &plan.settings,
        ),
    };
    let has_samples = !traj.is_empty();
    let joints = has_samples.then(|| joints_plot(&title, &cell.robot, traj, phases));
    let tracking = has_samples.then(|| {
        tracking_plot(
            &title,
            traj,
            phases,
            Some(settings.max_position_error),
            Some(settings.max_orientation_error),
        )
    });
    let tcp = tcp_plot(&title, cell, pick, &motion);
    Some(PlanPlots {
        joints,
        tcp,
        tracking,
    })
}

pub fn tcp_plot(title: &str, cell: &Cell, pick: &PickPlan, motion: &PlotMotion<'_>) -> TcpPlot {
    let g = &pick.grasps;
    let (traj, chosen_index, chosen_pose, chosen_label, review, failed) = match motion {
        PlotMotion::Grasp {
            plan,
            candidate,
            label,
            failed,
        } => (
            &plan.result.samples,
            *candidate,
            Some(plan.path.base_T_grasp),
            if *failed {
                format!("{label} (last tried, failed)")
            } else {
                format!("chosen: {label}")
            },
            None,
            *failed,
        ),
        PlotMotion::Review { plan } => (
            &plan.result.samples,
            None,
            None,
            String::new(),
            g.review
                .as_ref()
                .map(|r| review_mark(cell, plan, &r.centre_base)),
            false,
        ),
    };
    let mut grasps: Vec<GraspMark> = g
        .candidates
        .iter()
        .enumerate()
        .filter(|(i, _)| Some(*i) != chosen_index)
        .map(|(i, c)| {
            grasp_mark(
                format!("#{} obj {}", i + 1, c.object_id),
                &c.base_T_grasp,
                false,
            )
        })
        .collect();
    if let Some(p) = &chosen_pose {
        grasps.push(grasp_mark(chosen_label, p, true));
    }
    let approach = match motion {
        PlotMotion::Grasp { plan, .. } => Some(v3(&plan.path.base_T_approach.translation.vector)),
        PlotMotion::Review { .. } => None,
    };
    let start = traj
        .reached
        .first()
        .map(|p| v3(&p.translation.vector))
        .or_else(|| match motion {
            PlotMotion::Grasp { plan, .. } => Some(v3(&plan.path.base_T_view.translation.vector)),
            PlotMotion::Review { plan } => {
                Some(v3(&plan.path.point_at(0.0).0.pose.translation.vector))
            }
        });
    TcpPlot {
        title: title.to_string(),
        frame: "base".into(),
        path: path_pieces(traj, 1500),
        bin_edges: bin_edges(cell),
        start,
        approach,
        grasps,
        chosen_legend: if failed {
            "grasp frame tried last (its plan failed)".into()
        } else {
            "chosen grasp frame".into()
        },
        review,
    }
}

fn shape(name: String, geometry: &ShapeGeometry, base_T_shape: &Pose) -> Option<ReplayShape> {
    use super::replay::ShapeKind;
    let kind = match *geometry {
        ShapeGeometry::Box { size } => ShapeKind::Box { size },
        ShapeGeometry::Cylinder { radius, length } => ShapeKind::Cylinder { radius, length },
        ShapeGeometry::Capsule { radius, length } => ShapeKind::Capsule { radius, length },
        ShapeGeometry::Sphere { radius } => ShapeKind::Sphere { radius },
        ShapeGeometry::Mesh { .. } => return None,
    };
    Some(ReplayShape {
        name,
        kind,
        base_T_shape: pose_to_xyz_xyzw(base_T_shape),
    })
}

fn primitive_geometry(p: &crate::collision::Primitive) -> ShapeGeometry {
    use crate::collision::Primitive;
    match *p {
        Primitive::Box { size } => ShapeGeometry::Box { size },
        Primitive::Cylinder { radius, length } => ShapeGeometry::Cylinder { radius, length },
        Primitive::Capsule { radius, length } => ShapeGeometry::Capsule { radius, length },
        Primitive::Sphere { radius } => ShapeGeometry::Sphere { radius },
    }
}

/// The capture a pick was planned from, for the replay's camera view.
pub struct CaptureInput<'a> {
    pub input: &'a PerceptionInput,
    pub depth: Option<(&'a DepthImage, PinholeCamera)>,
}

/// The cell over time for the 3D replay: the arm's collision primitives (and tool and camera
/// housing) posed by FK at `rate_hz` along the plotted motion (at `q0` when there is none), the
/// bin, the objects of the candidates, the grasp frames, the TCP path, the camera and its
/// capture.
pub fn replay_scene(
    cell: &Cell,
    pick: &PickPlan,
    capture: Option<CaptureInput<'_>>,
    q0: &[f64],
    rate_hz: f64,
) -> Result<ReplayScene, VizError> {
    let bad = |e: String| VizError::Replay(e);
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(bad(format!(
            "frame rate must be positive, got {rate_hz} Hz"
        )));
    }
    let motion = plot_motion(pick);
    let title = format!("{} · {}", cell.config.name, cell.robot.name);
    let mut warnings = Vec::new();
    let model = &cell.robot;
    let bin: Vec<ReplayShape> = cell
        .bin_primitives_base()
        .iter()
        .enumerate()
        .filter_map(|(i, p)| shape(format!("bin_{i}"), &p.geometry, &p.object_T_shape))
        .collect();
    // Objects of the candidates, once each.
    let mut objects = Vec::new();
    let mut seen = Vec::new();
    for c in &pick.grasps.candidates {
        if seen.contains(&c.object_id) {
            continue;
        }
        seen.push(c.object_id);
        for (k, s) in cell.config.object.shape.iter().enumerate() {
            match shape(
                format!("obj_{}_{k}", c.object_id),
                &s.geometry,
                &(c.base_T_object * s.object_T_shape),
            ) {
                Some(sh) => objects.push(sh),
                None => warnings.push(format!(
                    "object {} shape {k} is a mesh: not shown",
                    c.object_id
                )),
            }
        }
    }
    let scene = collision_scene(cell).map_err(|e| bad(e.to_string()))?;
    let tool_parts = scene
        .tool_geometry
        .parts(None)
        .map_err(|e| bad(e.to_string()))?;
    let flange_T_cam = match cell.perception.mount {
        CameraMount::EyeInHand { flange_T_cam } => Some(flange_T_cam),
        CameraMount::EyeToHand { .. } => None,
    };
    let housing = match (flange_T_cam, cell.config.camera.body_size) {
        (Some(f), Some(size)) => Some(CameraBody::behind_lens(f, size)),
        _ => None,
    };
    // Fixed obstacles (tables, mounts) go with the bin.
    let base_T_world = cell.base_T_world();
    let mut bin: Vec<ReplayShape> = bin;
    for o in &cell.config.obstacles {
        match shape(
            o.name.clone(),
            &o.shape,
            &(base_T_world * o.world_T_obstacle),
        ) {
            Some(sh) => bin.push(sh),
            None => warnings.push(format!("obstacle '{}' is a mesh: not shown", o.name)),
        }
    }
    for l in &model.links {
        if l.shapes.is_empty() {
            warnings.push(format!(
                "link '{}' has no collision primitive: not shown",
                l.name
            ));
        }
        for (k, s) in l.shapes.iter().enumerate() {
            if matches!(s.geometry, ShapeGeometry::Mesh { .. }) {
                warnings.push(format!("link '{}' shape {k} is a mesh: not shown", l.name));
            }
        }
    }

    let (traj, phases): (Option<&Trajectory>, Vec<PhaseSpan>) = match &motion {
        Some(PlotMotion::Grasp { plan, .. }) => {
            (Some(&plan.result.samples), plan.path.phases().to_vec())
        }
        Some(PlotMotion::Review { plan }) => {
            (Some(&plan.result.samples), plan.path.phases().to_vec())
        }
        None => (None, Vec::new()),
    };
    let mut frames = Vec::new();
    let mut data = Data::new(model);
    let mut pose_frame = |t: f64, q: &[f64]| -> Result<ReplayFrame, VizError> {
        let base_T_tcp = forward_kinematics(model, &mut data, q)
            .map_err(|e| bad(e.to_string()))?
            .to_pose();
        let mut shapes = Vec::new();
        let mut base_T_flange = None;
        for (li, l) in model.links.iter().enumerate() {
            let base_T_link = base_T_link_at(model, &data, li);
            if l.name == model.tip {
                base_T_flange = Some(base_T_link);
            }
            for (k, s) in l.shapes.iter().enumerate() {
                if let Some(sh) = shape(
                    format!("{}_{k}", l.name),
                    &s.geometry,
                    &(base_T_link * s.link_T_shape.to_pose()),
                ) {
                    shapes.push(sh);
                }
            }
        }
        for p in &tool_parts {
            if let Some(sh) = shape(
                format!("tool.{}", p.name),
                &primitive_geometry(&p.primitive),
                &(base_T_tcp * p.pose),
            ) {
                shapes.push(sh);
            }
        }
        let base_T_flange = base_T_flange.unwrap_or(base_T_tcp * model.flange_T_tcp().inverse());
        if let Some(h) = &housing {
            if let Some(sh) = shape(
                "camera.body".into(),
                &ShapeGeometry::Box { size: h.size },
                &(base_T_flange * h.flange_T_body()),
            ) {
                shapes.push(sh);
            }
        }
        Ok(ReplayFrame {
            t,
            q: q.to_vec(),
            shapes,
            base_T_tcp: pose_to_xyz_xyzw(&base_T_tcp),
            base_T_cam: flange_T_cam.map(|f| pose_to_xyz_xyzw(&(base_T_flange * f))),
        })
    };
    match traj.filter(|t| !t.is_empty()) {
        Some(traj) => {
            let step = ((1.0 / (rate_hz * traj.dt)).round() as usize).max(1);
            let mut ks: Vec<usize> = (0..traj.len()).step_by(step).collect();
            if ks.last() != Some(&(traj.len() - 1)) {
                ks.push(traj.len() - 1);
            }
            for k in ks {
                frames.push(pose_frame(traj.t[k], traj.q_at(k))?);
            }
        }
        None => frames.push(pose_frame(0.0, q0)?),
    }
    let tcp = motion.as_ref().map(|m| tcp_plot(&title, cell, pick, m));
    let camera = capture.as_ref().map(|c| {
        let k = c.input.camera;
        ReplayCamera {
            width: k.width,
            height: k.height,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
        }
    });
    let capture = capture.map(|c| ReplayCapture {
        base_T_cam: pose_to_xyz_xyzw(&pick.grasps.base_T_cam),
        keypoints: c
            .input
            .objects
            .iter()
            .enumerate()
            .map(|(i, d)| {
                (
                    d.id.unwrap_or(i as u64),
                    d.keypoints
                        .iter()
                        .filter(|k| k[2] > 0.0)
                        .map(|k| [k[0], k[1]])
                        .collect(),
                )
            })
            .collect(),
        depth: c.depth.map(|(img, cam)| ReplayDepth {
            camera: ReplayCamera {
                width: cam.width,
                height: cam.height,
                fx: cam.fx,
                fy: cam.fy,
                cx: cam.cx,
                cy: cam.cy,
            },
            width: img.width,
            height: img.height,
            meters: img.data.clone(),
        }),
    });
    Ok(ReplayScene {
        title,
        joint_names: model.joint_names.clone(),
        world_T_base: pose_to_xyz_xyzw(&cell.world_T_base),
        bin,
        objects,
        tcp,
        phases: phase_marks(&phases, frames.last().map(|f| f.t)),
        frames,
        camera,
        capture,
        warnings,
    })
}
