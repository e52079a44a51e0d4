//! A 3D replay of a plan for the Rerun viewer (`rerun FILE.rrd`): the bin, the objects, the arm's
//! collision primitives posed over time, the tool and camera housing, the TCP path, the grasp
//! frames, the camera frustum moving with the arm, and the capture (depth image, keypoints).
//!
//! The scene is plain data ([`ReplayScene`], built by [`super::adapt::replay_scene`]); only
//! [`write_replay_rrd`] needs the `rerun` cargo feature (the SDK is large, so the default build
//! leaves it out and the function then returns [`VizError::RerunNotBuilt`]).

use super::tcp::TcpPlot;
use super::{PhaseMark, VizError};
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ShapeKind {
    /// Full edge lengths, centred on the shape frame.
    Box {
        size: [f64; 3],
    },
    /// Along the shape's z, centred; `length` is the full height.
    Cylinder {
        radius: f64,
        length: f64,
    },
    /// Along the shape's z, centred; `length` is the cylinder part without the caps.
    Capsule {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
}

/// A primitive posed in the base frame (`base_T_shape` as [x, y, z, qx, qy, qz, qw]).
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayShape {
    pub name: String,
    pub kind: ShapeKind,
    pub base_T_shape: [f64; 7],
}

/// The arm at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayFrame {
    pub t: f64,
    pub q: Vec<f64>,
    /// Link primitives, then the tool's and the camera housing's.
    pub shapes: Vec<ReplayShape>,
    pub base_T_tcp: [f64; 7],
    /// The eye-in-hand camera (optical frame: x right, y down, z forward).
    pub base_T_cam: Option<[f64; 7]>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayCamera {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ReplayDepth {
    pub camera: ReplayCamera,
    pub width: usize,
    pub height: usize,
    /// Metres, row-major; NaN where there is no measurement.
    pub meters: Vec<f32>,
}

/// The capture the pick was planned from.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayCapture {
    pub base_T_cam: [f64; 7],
    /// Visible keypoints (pixels of the colour camera) per detected object id.
    pub keypoints: Vec<(u64, Vec<[f64; 2]>)>,
    pub depth: Option<ReplayDepth>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ReplayScene {
    pub title: String,
    pub joint_names: Vec<String>,
    /// The cell frame (z up) from the robot base.
    pub world_T_base: [f64; 7],
    pub bin: Vec<ReplayShape>,
    pub objects: Vec<ReplayShape>,
    /// TCP path, approach point, grasp frames and re-view circle (the same data as `tcp.svg`).
    pub tcp: Option<TcpPlot>,
    pub phases: Vec<PhaseMark>,
    pub frames: Vec<ReplayFrame>,
    /// The colour camera's intrinsics (its frustum).
    pub camera: Option<ReplayCamera>,
    pub capture: Option<ReplayCapture>,
    /// What could not be shown (mesh-only links, for example).
    pub warnings: Vec<String>,
}

impl ReplayScene {
    pub fn validate(&self) -> Result<(), VizError> {
        if self.frames.is_empty() {
            return Err(VizError::Replay("no arm configuration to show".into()));
        }
        if let Some(k) = self
            .frames
            .windows(2)
            .position(|w| w[1].t.partial_cmp(&w[0].t).is_none_or(|o| o.is_lt()))
        {
            return Err(VizError::Replay(format!(
                "frame {} at t = {} s comes before the one ahead of it (t = {} s)",
                k + 1,
                self.frames[k + 1].t,
                self.frames[k].t
            )));
        }
        Ok(())
    }
}

#[cfg(not(feature = "rerun"))]
pub fn write_replay_rrd(_path: &Path, scene: &ReplayScene) -> Result<(), VizError> {
    scene.validate()?;
    Err(VizError::RerunNotBuilt)
}

/// Writes the scene as a Rerun recording (`.rrd`), on the timeline "time" in seconds of motion.
#[cfg(feature = "rerun")]
pub fn write_replay_rrd(path: &Path, scene: &ReplayScene) -> Result<(), VizError> {
    scene.validate()?;
    rrd::write(path, scene).map_err(|e| VizError::Replay(format!("{}: {e}", path.display())))
}

#[cfg(feature = "rerun")]
mod rrd {
    use super::*;
    use rerun::{
        Arrows3D, Boxes3D, Capsules3D, Color, Cylinders3D, DepthImage, Ellipsoids3D, LineStrips3D,
        Pinhole, Points2D, Points3D, Quaternion, RecordingStream, Scalars, TextDocument,
        Transform3D, TransformAxes3D, ViewCoordinates,
    };

    type Res = Result<(), Box<dyn std::error::Error>>;

    fn f(v: &[f64; 3]) -> [f32; 3] {
        [v[0] as f32, v[1] as f32, v[2] as f32]
    }

    fn transform(p: &[f64; 7]) -> Transform3D {
        Transform3D::from_translation_rotation(
            [p[0] as f32, p[1] as f32, p[2] as f32],
            Quaternion::from_xyzw([p[3] as f32, p[4] as f32, p[5] as f32, p[6] as f32]),
        )
    }

    fn rotate(q: &[f64; 7], v: [f64; 3]) -> [f64; 3] {
        let r = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            q[6], q[3], q[4], q[5],
        ));
        let w = r * nalgebra::Vector3::from(v);
        [w.x, w.y, w.z]
    }

    fn pinhole(c: &ReplayCamera) -> Pinhole {
        Pinhole::from_focal_length_and_resolution(
            [c.fx as f32, c.fy as f32],
            [c.width as f32, c.height as f32],
        )
        .with_principal_point([c.cx as f32, c.cy as f32])
        .with_camera_xyz(rerun::components::ViewCoordinates::RDF)
        .with_image_plane_distance(0.1)
    }

    /// Logs a set of primitives as one batch per kind under `entity`.
    fn log_shapes(
        rec: &RecordingStream,
        entity: &str,
        shapes: &[ReplayShape],
        colour: Color,
        static_: bool,
    ) -> Res {
        let log = |path: String, a: &dyn rerun::AsComponents| -> Res {
            if static_ {
                rec.log_static(path, a)?;
            } else {
                rec.log(path, a)?;
            }
            Ok(())
        };
        let quat = |p: &[f64; 7]| {
            Quaternion::from_xyzw([p[3] as f32, p[4] as f32, p[5] as f32, p[6] as f32])
        };
        let pos = |p: &[f64; 7]| [p[0] as f32, p[1] as f32, p[2] as f32];
        let (mut boxes, mut caps, mut cyls, mut balls) = (vec![], vec![], vec![], vec![]);
        for s in shapes {
            match s.kind {
                ShapeKind::Box { .. } => boxes.push(s),
                ShapeKind::Capsule { .. } => caps.push(s),
                ShapeKind::Cylinder { .. } => cyls.push(s),
                ShapeKind::Sphere { .. } => balls.push(s),
            }
        }
        if !boxes.is_empty() {
            let half = boxes.iter().map(|s| match s.kind {
                ShapeKind::Box { size } => [
                    0.5 * size[0] as f32,
                    0.5 * size[1] as f32,
                    0.5 * size[2] as f32,
                ],
                _ => [0.0; 3],
            });
            log(
                format!("{entity}/boxes"),
                &Boxes3D::from_centers_and_half_sizes(
                    boxes.iter().map(|s| pos(&s.base_T_shape)),
                    half,
                )
                .with_quaternions(boxes.iter().map(|s| quat(&s.base_T_shape)))
                .with_colors([colour])
                .with_fill_mode(rerun::FillMode::Solid),
            )?;
        }
        if !caps.is_empty() {
            let (len, rad): (Vec<f32>, Vec<f32>) = caps
                .iter()
                .map(|s| match s.kind {
                    ShapeKind::Capsule { radius, length } => (length as f32, radius as f32),
                    _ => (0.0, 0.0),
                })
                .unzip();
            // Rerun's capsule runs from its origin along +z: shift the centre back by half.
            let starts = caps.iter().map(|s| {
                let p = &s.base_T_shape;
                let l = match s.kind {
                    ShapeKind::Capsule { length, .. } => length,
                    _ => 0.0,
                };
                let d = rotate(p, [0.0, 0.0, -0.5 * l]);
                [
                    (p[0] + d[0]) as f32,
                    (p[1] + d[1]) as f32,
                    (p[2] + d[2]) as f32,
                ]
            });
            log(
                format!("{entity}/capsules"),
                &Capsules3D::from_lengths_and_radii(len, rad)
                    .with_translations(starts)
                    .with_quaternions(caps.iter().map(|s| quat(&s.base_T_shape)))
                    .with_colors([colour])
                    .with_fill_mode(rerun::FillMode::Solid),
            )?;
        }
        if !cyls.is_empty() {
            let (len, rad): (Vec<f32>, Vec<f32>) = cyls
                .iter()
                .map(|s| match s.kind {
                    ShapeKind::Cylinder { radius, length } => (length as f32, radius as f32),
                    _ => (0.0, 0.0),
                })
                .unzip();
            log(
                format!("{entity}/cylinders"),
                &Cylinders3D::from_lengths_and_radii(len, rad)
                    .with_centers(cyls.iter().map(|s| pos(&s.base_T_shape)))
                    .with_quaternions(cyls.iter().map(|s| quat(&s.base_T_shape)))
                    .with_colors([colour])
                    .with_fill_mode(rerun::FillMode::Solid),
            )?;
        }
        if !balls.is_empty() {
            log(
                format!("{entity}/spheres"),
                &Ellipsoids3D::from_centers_and_radii(
                    balls.iter().map(|s| pos(&s.base_T_shape)),
                    balls.iter().map(|s| match s.kind {
                        ShapeKind::Sphere { radius } => radius as f32,
                        _ => 0.0,
                    }),
                )
                .with_colors([colour])
                .with_fill_mode(rerun::FillMode::Solid),
            )?;
        }
        Ok(())
    }

    pub(super) fn write(path: &Path, scene: &ReplayScene) -> Res {
        let rec = rerun::RecordingStreamBuilder::new("pickcell").save(path)?;
        rec.log_static("cell", &ViewCoordinates::RIGHT_HAND_Z_UP())?;
        rec.log_static("cell/base", &transform(&scene.world_T_base))?;
        let mut notes = format!("# {}\n\nPhases:\n", scene.title);
        for p in &scene.phases {
            notes.push_str(&format!("- {}: {:.3}–{:.3} s\n", p.name, p.start, p.end));
        }
        if !scene.warnings.is_empty() {
            notes.push_str("\nNot shown:\n");
            for w in &scene.warnings {
                notes.push_str(&format!("- {w}\n"));
            }
        }
        rec.log_static(
            "notes",
            &TextDocument::new(notes).with_media_type(rerun::MediaType::markdown()),
        )?;
        log_shapes(
            &rec,
            "cell/base/bin",
            &scene.bin,
            Color::from_unmultiplied_rgba(150, 150, 150, 90),
            true,
        )?;
        log_shapes(
            &rec,
            "cell/base/objects",
            &scene.objects,
            Color::from_rgb(230, 180, 60),
            true,
        )?;

        if let Some(tcp) = &scene.tcp {
            let strips: Vec<Vec<[f32; 3]>> = tcp
                .path
                .iter()
                .map(|p| p.points.iter().map(f).collect())
                .collect();
            if !strips.is_empty() {
                let labels: Vec<String> = tcp.path.iter().map(|p| p.phase.clone()).collect();
                rec.log_static(
                    "cell/base/tcp_path",
                    &LineStrips3D::new(strips)
                        .with_labels(labels)
                        .with_radii([0.002])
                        .with_colors([Color::from_rgb(31, 119, 180)]),
                )?;
            }
            if let Some(a) = &tcp.approach {
                rec.log_static(
                    "cell/base/approach_point",
                    &Points3D::new([f(a)])
                        .with_radii([0.006])
                        .with_labels(["approach point"]),
                )?;
            }
            for (name, chosen) in [("chosen", true), ("others", false)] {
                let g: Vec<_> = tcp.grasps.iter().filter(|g| g.chosen == chosen).collect();
                if g.is_empty() {
                    continue;
                }
                let colour = if chosen {
                    Color::from_rgb(214, 39, 40)
                } else {
                    Color::from_rgb(150, 150, 150)
                };
                // The approach axis ends at the grasp point; the x axis starts there.
                let mut origins = Vec::new();
                let mut vectors = Vec::new();
                let mut colours = Vec::new();
                let mut labels = Vec::new();
                for m in &g {
                    let z = m.z_axis.map(|v| 0.06 * v);
                    origins.push([
                        (m.position[0] - z[0]) as f32,
                        (m.position[1] - z[1]) as f32,
                        (m.position[2] - z[2]) as f32,
                    ]);
                    vectors.push(f(&z));
                    colours.push(colour);
                    labels.push(m.label.clone());
                    origins.push(f(&m.position));
                    vectors.push(f(&m.x_axis.map(|v| 0.03 * v)));
                    colours.push(Color::from_rgb(44, 160, 44));
                    labels.push(String::new());
                }
                rec.log_static(
                    format!("cell/base/grasps/{name}"),
                    &Arrows3D::from_vectors(vectors)
                        .with_origins(origins)
                        .with_colors(colours)
                        .with_labels(labels)
                        .with_radii([if chosen { 0.003 } else { 0.0015 }]),
                )?;
            }
            if let Some(r) = &tcp.review {
                rec.log_static(
                    "cell/base/review_circle",
                    &LineStrips3D::new([
                        r.circle.iter().map(f).collect::<Vec<_>>(),
                        r.camera_path.iter().map(f).collect(),
                    ])
                    .with_labels(["re-view circle", "camera arc"])
                    .with_colors([Color::from_rgb(23, 150, 170), Color::from_rgb(214, 39, 40)])
                    .with_radii([0.0015, 0.003]),
                )?;
            }
        }

        if let Some(c) = &scene.capture {
            rec.log_static("cell/base/capture", &transform(&c.base_T_cam))?;
            if let Some(k) = &scene.camera {
                rec.log_static("cell/base/capture/image", &pinhole(k))?;
                for (id, pts) in &c.keypoints {
                    if pts.is_empty() {
                        continue;
                    }
                    rec.log_static(
                        format!("cell/base/capture/image/keypoints/obj_{id}"),
                        &Points2D::new(pts.iter().map(|p| [p[0] as f32, p[1] as f32]))
                            .with_radii([3.0]),
                    )?;
                }
            }
            if let Some(d) = &c.depth {
                rec.log_static("cell/base/capture/depth", &pinhole(&d.camera))?;
                let bytes: Vec<u8> = d.meters.iter().flat_map(|v| v.to_le_bytes()).collect();
                rec.log_static(
                    "cell/base/capture/depth",
                    &DepthImage::from_data_type_and_bytes(
                        bytes,
                        [d.width as u32, d.height as u32],
                        rerun::ChannelDatatype::F32,
                    )
                    .with_meter(1.0),
                )?;
            }
        }
        if let Some(k) = &scene.camera {
            rec.log_static("cell/base/camera/image", &pinhole(k))?;
        }
        rec.log_static("cell/base/tcp", &TransformAxes3D::new(0.05))?;

        for fr in &scene.frames {
            rec.set_duration_secs("time", fr.t);
            log_shapes(
                &rec,
                "cell/base/arm",
                &fr.shapes,
                Color::from_rgb(120, 150, 200),
                false,
            )?;
            rec.log("cell/base/tcp", &transform(&fr.base_T_tcp))?;
            if let Some(c) = &fr.base_T_cam {
                rec.log("cell/base/camera", &transform(c))?;
            }
            for (name, q) in scene.joint_names.iter().zip(&fr.q) {
                rec.log(format!("joints/{name}"), &Scalars::new([*q]))?;
            }
        }
        rec.flush_blocking()?;
        Ok(())
    }
}
