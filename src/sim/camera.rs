//! The simulated RGB-D camera, eye-in-hand (`flange_T_cam`) or fixed (`world_T_cam`). Frames are
//! optical (x right, y down, z forward); pixel (column i, row j) has its centre at (u, v) = (i, j)
//! (the OpenCV convention of `perception::camera`).
//!
//! Rendered only on [`SimCamera::capture`]:
//! - depth: one ray per depth pixel through the whole scene (bin, objects, arm, tool) with
//!   rapier's query pipeline; metres along the optical axis; 0 where nothing is hit within
//!   [min_depth, max_depth] and at seeded holes; seeded Gaussian noise σ = a + b z².
//! - detections, as a keypoint detector would give them: each object's model keypoints projected
//!   into the colour image. A keypoint inside the image is *visible* (COCO 2) when the ray from
//!   the camera meets nothing (the object itself included) until `occlusion_tolerance` before
//!   the keypoint, else *occluded* (1); outside the image or behind the camera it is *not found*
//!   (0, at [0, 0]).
//!   Then seeded pixel noise, outliers and dropouts (dropped → 0). Axisymmetric objects report
//!   the keypoints of the generatrix facing the camera (seed 000's dynamic keypoints).
//! - mask area ratio: over the object's surface samples that face the camera and are not hidden
//!   by the object itself (its full mask if it were alone and the image unbounded), the fraction
//!   that is inside the image and not occluded by anything else, each sample weighted by the
//!   image area it covers (area element × cos of the viewing angle × r / z³), as a mask's pixel
//!   count weighs it: a plate's edges, seen at a grazing angle, count for almost nothing.
//! - score: 0.6 + 0.4 × mask area ratio plus seeded noise, in [0, 1]; boxes bound the visible
//!   samples and keypoints. Objects under `min_mask_area_ratio` are not detected.

use super::arm::SimArm;
use super::world::{gaussian, invalid, SimWorld};
use super::{check_finite, vec_to_rapier, SimError};
use crate::spatial::Pose;
use nalgebra::{Point3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::Ray;

/// A pinhole view: image size and intrinsics (pixels); field names as `perception::PinholeCamera`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CameraView {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl CameraView {
    /// A view of the given size and horizontal field of view, principal point at the centre.
    pub fn with_fov(width: u32, height: u32, horizontal_fov: f64) -> CameraView {
        let fx = 0.5 * width as f64 / (0.5 * horizontal_fov).tan();
        CameraView {
            width,
            height,
            fx,
            fy: fx,
            cx: 0.5 * (width as f64 - 1.0),
            cy: 0.5 * (height as f64 - 1.0),
        }
    }

    /// The same optics at another resolution (intrinsics scaled; pixel centres kept consistent).
    pub fn scaled_to(&self, width: u32, height: u32) -> CameraView {
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        CameraView {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
        }
    }

    pub fn problems(&self, what: &str) -> Vec<String> {
        let mut p = Vec::new();
        if self.width == 0 || self.height == 0 {
            p.push(format!("{what}: image size must be at least 1x1"));
        }
        for (n, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                p.push(format!("{what}.{n} must be > 0, got {v}"));
            }
        }
        for (n, v) in [("cx", self.cx), ("cy", self.cy)] {
            if !v.is_finite() {
                p.push(format!("{what}.{n} must be finite, got {v}"));
            }
        }
        p
    }

    #[inline]
    pub fn project(&self, p_cam: &Vector3<f64>) -> Option<[f64; 2]> {
        (p_cam.z > 0.0).then(|| {
            [
                self.fx * p_cam.x / p_cam.z + self.cx,
                self.fy * p_cam.y / p_cam.z + self.cy,
            ]
        })
    }

    #[inline]
    pub fn contains(&self, u: f64, v: f64) -> bool {
        u >= -0.5 && v >= -0.5 && u < self.width as f64 - 0.5 && v < self.height as f64 - 0.5
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CameraMount {
    EyeInHand { flange_T_cam: Pose },
    Fixed { world_T_cam: Pose },
}

/// Sensor noise, all seeded through the capture's generator.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CaptureNoise {
    /// Depth noise σ = `depth_std` + `depth_std_quadratic` × z² (m).
    pub depth_std: f64,
    pub depth_std_quadratic: f64,
    /// Probability that a depth pixel is a hole (0).
    pub depth_hole_probability: f64,
    /// Keypoint pixel noise σ per axis (px).
    pub keypoint_std_px: f64,
    /// Probability that a found keypoint is dropped (reported not found).
    pub keypoint_dropout: f64,
    /// Probability that a found keypoint is an outlier, moved uniformly up to
    /// `keypoint_outlier_px` in u and v.
    pub keypoint_outlier_probability: f64,
    pub keypoint_outlier_px: f64,
    /// σ of the detection score noise.
    pub score_std: f64,
}

impl Default for CaptureNoise {
    fn default() -> Self {
        CaptureNoise {
            depth_std: 0.001,
            depth_std_quadratic: 0.0019,
            depth_hole_probability: 0.005,
            keypoint_std_px: 1.0,
            keypoint_dropout: 0.0,
            keypoint_outlier_probability: 0.0,
            keypoint_outlier_px: 30.0,
            score_std: 0.02,
        }
    }
}

impl CaptureNoise {
    /// No noise at all (exact renders, for tests and ground truth).
    pub fn none() -> CaptureNoise {
        CaptureNoise {
            depth_std: 0.0,
            depth_std_quadratic: 0.0,
            depth_hole_probability: 0.0,
            keypoint_std_px: 0.0,
            keypoint_dropout: 0.0,
            keypoint_outlier_probability: 0.0,
            keypoint_outlier_px: 0.0,
            score_std: 0.0,
        }
    }

    fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        for (n, v) in [
            ("depth_std", self.depth_std),
            ("depth_std_quadratic", self.depth_std_quadratic),
            ("keypoint_std_px", self.keypoint_std_px),
            ("keypoint_outlier_px", self.keypoint_outlier_px),
            ("score_std", self.score_std),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                p.push(format!("noise.{n} must be >= 0, got {v}"));
            }
        }
        for (n, v) in [
            ("depth_hole_probability", self.depth_hole_probability),
            ("keypoint_dropout", self.keypoint_dropout),
            (
                "keypoint_outlier_probability",
                self.keypoint_outlier_probability,
            ),
        ] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                p.push(format!("noise.{n} must be in [0, 1], got {v}"));
            }
        }
        p
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct SimCamera {
    pub mount: CameraMount,
    /// The colour camera: keypoints and boxes are in its pixels.
    pub color: CameraView,
    /// The depth camera (same optical centre and axes), 160 × 120 by default.
    pub depth: CameraView,
    pub min_depth: f64,
    pub max_depth: f64,
    pub noise: CaptureNoise,
    /// The segment from the camera must be free up to this far before a keypoint (or surface
    /// sample) for it to count as seen (m). Keep it below the thinnest occluder: a 2 mm pack
    /// lying on another must hide it.
    pub occlusion_tolerance: f64,
    pub min_mask_area_ratio: f64,
}

impl SimCamera {
    /// A camera with a 160 × 120 depth image of the colour camera's optics, depth from 0.2 m to
    /// 3 m, default noise.
    pub fn new(mount: CameraMount, color: CameraView) -> SimCamera {
        SimCamera {
            mount,
            color,
            depth: color.scaled_to(160, 120),
            min_depth: 0.2,
            max_depth: 3.0,
            noise: CaptureNoise::default(),
            occlusion_tolerance: 0.001,
            min_mask_area_ratio: 0.05,
        }
    }

    pub fn problems(&self) -> Vec<String> {
        let mut p = self.color.problems("color");
        p.extend(self.depth.problems("depth"));
        p.extend(self.noise.problems());
        if !(self.min_depth.is_finite() && self.min_depth >= 0.0 && self.max_depth > self.min_depth)
        {
            p.push(format!(
                "depth range must satisfy 0 <= min_depth < max_depth, got [{}, {}]",
                self.min_depth, self.max_depth
            ));
        }
        if !(self.occlusion_tolerance.is_finite() && self.occlusion_tolerance > 0.0) {
            p.push(format!(
                "occlusion_tolerance must be > 0, got {}",
                self.occlusion_tolerance
            ));
        }
        if !(self.min_mask_area_ratio.is_finite()
            && (0.0..=1.0).contains(&self.min_mask_area_ratio))
        {
            p.push(format!(
                "min_mask_area_ratio must be in [0, 1], got {}",
                self.min_mask_area_ratio
            ));
        }
        p
    }

    /// `world_T_cam` now. An eye-in-hand camera needs the arm.
    pub fn world_T_cam(&self, world: &SimWorld, arm: Option<&SimArm>) -> Result<Pose, SimError> {
        match &self.mount {
            CameraMount::Fixed { world_T_cam } => Ok(*world_T_cam),
            CameraMount::EyeInHand { flange_T_cam } => {
                let arm = arm.ok_or_else(|| SimError::Invalid {
                    what: "capture".into(),
                    problems: vec!["an eye-in-hand camera needs the arm".into()],
                })?;
                Ok(arm.flange_pose(world) * flange_T_cam)
            }
        }
    }

    /// Renders the depth image and the detections now.
    pub fn capture(
        &self,
        world: &SimWorld,
        arm: Option<&SimArm>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Capture, SimError> {
        invalid("camera", self.problems())?;
        let world_T_cam = self.world_T_cam(world, arm)?;
        check_finite(
            "world_T_cam translation",
            world_T_cam.translation.vector.as_slice(),
        )?;
        let depth = self.render_depth(world, &world_T_cam, rng);
        let detections = self.detect(world, &world_T_cam, rng);
        let (q, base_T_flange) = match arm {
            Some(a) => (Some(a.read(world).0), Some(a.base_T_flange(world))),
            None => (None, None),
        };
        Ok(Capture {
            time: world.time(),
            color: self.color,
            depth_view: self.depth,
            world_T_cam,
            base_T_flange,
            q,
            depth,
            detections,
        })
    }

    /// Depth image only (metres along the optical axis, 0 = no data), row-major.
    pub fn render_depth(
        &self,
        world: &SimWorld,
        world_T_cam: &Pose,
        rng: &mut ChaCha8Rng,
    ) -> Vec<f32> {
        let k = &self.depth;
        let (w, h) = (k.width as usize, k.height as usize);
        let mut out = vec![0f32; w * h];
        let qp = world.physics.query_pipeline();
        let origin = vec_to_rapier(&world_T_cam.translation.vector);
        let rot = world_T_cam.rotation;
        let n = &self.noise;
        for j in 0..h {
            for i in 0..w {
                // Direction with unit z in the camera frame: the ray parameter is the depth.
                let d_cam = Vector3::new((i as f64 - k.cx) / k.fx, (j as f64 - k.cy) / k.fy, 1.0);
                let ray = Ray::new(origin, vec_to_rapier(&(rot * d_cam)));
                let hit = qp.cast_ray(&ray, self.max_depth as f32, true);
                let mut z = match hit {
                    Some((_, toi)) if (toi as f64) >= self.min_depth => toi as f64,
                    _ => 0.0,
                };
                if z > 0.0 {
                    if n.depth_hole_probability > 0.0
                        && rng.random::<f64>() < n.depth_hole_probability
                    {
                        z = 0.0;
                    } else {
                        let sigma = n.depth_std + n.depth_std_quadratic * z * z;
                        if sigma > 0.0 {
                            z = (z + sigma * gaussian(rng)).max(0.0);
                        }
                    }
                }
                out[j * w + i] = z as f32;
            }
        }
        out
    }

    /// Whether nothing (the object itself included) lies on the segment from the camera to
    /// `occlusion_tolerance` before `p_world`: a point on a surface is seen. Testing the free
    /// segment rather than "the first hit is the object" keeps points on edges and corners,
    /// where a ray may graze past the object, from being called occluded.
    fn sees(&self, world: &SimWorld, origin: &Vector3<f64>, p_world: &Vector3<f64>) -> bool {
        let d = p_world - origin;
        let dist = d.norm();
        let free = dist - self.occlusion_tolerance;
        if free <= 0.0 {
            return true;
        }
        let ray = Ray::new(vec_to_rapier(origin), vec_to_rapier(&(d / dist)));
        world
            .physics
            .query_pipeline()
            .cast_ray(&ray, free as f32, true)
            .is_none()
    }

    /// Whether the object itself hides `p_world` from the camera (ignoring everything else).
    fn self_hidden(
        &self,
        world: &SimWorld,
        origin: &Vector3<f64>,
        p_world: &Vector3<f64>,
        index: usize,
    ) -> bool {
        let d = p_world - origin;
        let dist = d.norm();
        if dist <= 1e-9 {
            return false;
        }
        let ray = Ray::new(vec_to_rapier(origin), vec_to_rapier(&(d / dist)));
        let limit = dist - self.occlusion_tolerance;
        world.objects[index].colliders.iter().any(|h| {
            world.physics.colliders.get(*h).is_some_and(|c| {
                let pose = super::world::collider_pose(&world.physics.bodies, c);
                c.shape()
                    .cast_ray(&pose, &ray, dist as f32, true)
                    .is_some_and(|toi| (toi as f64) < limit)
            })
        })
    }

    fn detect(
        &self,
        world: &SimWorld,
        world_T_cam: &Pose,
        rng: &mut ChaCha8Rng,
    ) -> Vec<SimDetection> {
        let origin = world_T_cam.translation.vector;
        let cam_T_world = world_T_cam.inverse();
        let n = &self.noise;
        let mut out = Vec::new();
        for index in world.active_objects() {
            let o = &world.objects[index];
            let spec = &world.specs[o.spec];
            let world_T_obj = super::from_rapier(world.physics.bodies[o.body].position());
            let to_cam = |p_world: &Vector3<f64>| cam_T_world * Point3::from(*p_world);

            // Mask area ratio from the surface samples.
            let mut full = 0.0f64;
            let mut seen = 0usize;
            let mut seen_area = 0.0f64;
            let mut bbox = [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ];
            let grow = |uv: [f64; 2], b: &mut [f64; 4]| {
                b[0] = b[0].min(uv[0]);
                b[1] = b[1].min(uv[1]);
                b[2] = b[2].max(uv[0]);
                b[3] = b[3].max(uv[1]);
            };
            for sample in &world.surface[o.spec] {
                let pw = (world_T_obj * Point3::from(sample.position)).coords;
                let nw = world_T_obj.rotation * sample.normal;
                let ray = pw - origin;
                let r = ray.norm();
                let cos_view = -nw.dot(&ray) / r.max(1e-12);
                if cos_view <= 0.0 {
                    continue; // back-facing
                }
                let pc = to_cam(&pw).coords;
                // Image area of the element: solid angle dA cos / r², times r³ / z³ off-axis.
                let image_area = if pc.z > 1e-9 {
                    sample.area * cos_view * r / pc.z.powi(3)
                } else {
                    0.0
                };
                let uv = self.color.project(&pc);
                let in_image = uv.filter(|&[u, v]| self.color.contains(u, v));
                if let Some(uv) = in_image.filter(|_| self.sees(world, &origin, &pw)) {
                    full += image_area;
                    seen += 1;
                    seen_area += image_area;
                    grow(uv, &mut bbox);
                } else if !self.self_hidden(world, &origin, &pw, index) {
                    full += image_area;
                }
            }
            let ratio = if full > 0.0 {
                (seen_area / full).min(1.0)
            } else {
                0.0
            };
            if seen == 0 || ratio < self.min_mask_area_ratio {
                continue;
            }

            // A two-sided plate seen from its −z side shows its other face: the detector
            // reports the model keypoints on that face, in the turned-over frame.
            let world_T_obj = match spec.two_sided_thickness {
                Some(t) if (world_T_obj.inverse() * Point3::from(origin)).z < -0.5 * t => {
                    world_T_obj
                        * Pose::from_parts(
                            nalgebra::Translation3::new(0.0, 0.0, -t),
                            UnitQuaternion::from_axis_angle(
                                &Vector3::x_axis(),
                                std::f64::consts::PI,
                            ),
                        )
                }
                _ => world_T_obj,
            };
            // Keypoints, turned to the generatrix facing the camera for axisymmetric objects.
            let obj_T_kp = match &spec.symmetry_axis {
                Some(axis) => facing_rotation(
                    spec,
                    axis,
                    &(world_T_obj.inverse() * Point3::from(origin)).coords,
                ),
                None => UnitQuaternion::identity(),
            };
            let mut keypoints = Vec::with_capacity(spec.keypoints.len());
            let mut keypoints_cam = Vec::with_capacity(spec.keypoints.len());
            for kp in &spec.keypoints {
                let pw = (world_T_obj * Point3::from(obj_T_kp * kp)).coords;
                let pc = to_cam(&pw).coords;
                keypoints_cam.push(pc);
                let Some([u, v]) = self.color.project(&pc) else {
                    keypoints.push([0.0, 0.0, 0.0]);
                    continue;
                };
                if !self.color.contains(u, v) {
                    keypoints.push([0.0, 0.0, 0.0]);
                    continue;
                }
                let vis = if self.sees(world, &origin, &pw) {
                    2.0
                } else {
                    1.0
                };
                if vis == 2.0 {
                    grow([u, v], &mut bbox);
                }
                // Noise in a fixed order per keypoint so that the stream stays aligned.
                let (eu, ev) = (gaussian(rng), gaussian(rng));
                let (r_out, r_drop) = (rng.random::<f64>(), rng.random::<f64>());
                let (ou, ov) = (
                    rng.random::<f64>() * 2.0 - 1.0,
                    rng.random::<f64>() * 2.0 - 1.0,
                );
                let mut uu = u + n.keypoint_std_px * eu;
                let mut vv = v + n.keypoint_std_px * ev;
                if r_out < n.keypoint_outlier_probability {
                    uu += ou * n.keypoint_outlier_px;
                    vv += ov * n.keypoint_outlier_px;
                }
                if r_drop < n.keypoint_dropout || !self.color.contains(uu, vv) {
                    keypoints.push([0.0, 0.0, 0.0]);
                } else {
                    keypoints.push([uu, vv, vis]);
                }
            }
            let score = (0.6 + 0.4 * ratio + n.score_std * gaussian(rng)).clamp(0.0, 1.0);
            let (w, h) = (self.color.width as f64, self.color.height as f64);
            // The box covers the pixels of the seen points (half a pixel around each centre).
            let bbox = PixelBox {
                u_min: (bbox[0] - 0.5).max(-0.5),
                v_min: (bbox[1] - 0.5).max(-0.5),
                u_max: (bbox[2] + 0.5).min(w - 0.5),
                v_max: (bbox[3] + 0.5).min(h - 0.5),
            };
            out.push(SimDetection {
                class: spec.class.clone(),
                score,
                bbox,
                mask_area_ratio: ratio,
                keypoints,
                truth: DetectionTruth {
                    object: index,
                    world_T_object: world_T_obj,
                    keypoints_cam,
                },
            });
        }
        // A detector lists its detections by score.
        out.sort_by(|a, b| {
            b.score
                .total_cmp(&a.score)
                .then(a.truth.object.cmp(&b.truth.object))
        });
        out
    }
}

/// Rotation about the symmetry axis (object frame) that turns the keypoints' generatrix towards
/// the viewer at `viewer_obj`.
fn facing_rotation(
    spec: &super::ObjectSpec,
    axis: &Vector3<f64>,
    viewer_obj: &Vector3<f64>,
) -> UnitQuaternion<f64> {
    let a = axis.normalize();
    let radial = |v: &Vector3<f64>| v - a * a.dot(v);
    let Some(g) = spec
        .keypoints
        .iter()
        .map(radial)
        .find(|r| r.norm() > 1e-9)
        .map(|r| r.normalize())
    else {
        return UnitQuaternion::identity();
    };
    let Some(t) = radial(viewer_obj).try_normalize(1e-9) else {
        return UnitQuaternion::identity();
    };
    let angle = a.dot(&g.cross(&t)).atan2(g.dot(&t));
    UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(a), angle)
}

/// Ground truth attached to a detection (not part of a real detector's output).
#[derive(Debug, Clone, PartialEq)]
pub struct DetectionTruth {
    /// Index into [`SimWorld::objects`].
    pub object: usize,
    /// The object frame the detection describes (for a two-sided plate seen from below, the
    /// turned-over frame of the face in view).
    pub world_T_object: Pose,
    /// The reported model keypoints in the camera frame, before noise (m).
    pub keypoints_cam: Vec<Vector3<f64>>,
}

/// Pixel box [u_min, v_min] – [u_max, v_max] in colour pixels (as `perception::BBox`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PixelBox {
    pub u_min: f64,
    pub v_min: f64,
    pub u_max: f64,
    pub v_max: f64,
}

/// One detected object (fields as `perception::Detection`).
#[derive(Debug, Clone, PartialEq)]
pub struct SimDetection {
    pub class: String,
    pub score: f64,
    pub bbox: PixelBox,
    pub mask_area_ratio: f64,
    /// `[u, v, visibility]` per model keypoint (COCO: 0 not found at [0, 0], 1 occluded, 2 visible).
    pub keypoints: Vec<[f64; 3]>,
    pub truth: DetectionTruth,
}

/// One capture: what the sensor and the detector delivered.
#[derive(Debug, Clone, PartialEq)]
pub struct Capture {
    /// World time of the capture (s).
    pub time: f64,
    pub color: CameraView,
    pub depth_view: CameraView,
    pub world_T_cam: Pose,
    /// The arm state at capture, when the arm was given.
    pub base_T_flange: Option<Pose>,
    pub q: Option<Vec<f64>>,
    /// Depth (m along the optical axis, 0 = no data), row-major, `depth_view` size.
    pub depth: Vec<f32>,
    pub detections: Vec<SimDetection>,
}

impl Capture {
    /// Depth at pixel (column, row), when valid.
    pub fn depth_at(&self, col: usize, row: usize) -> Option<f64> {
        let w = self.depth_view.width as usize;
        if col >= w || row >= self.depth_view.height as usize {
            return None;
        }
        let z = self.depth[row * w + col];
        (z > 0.0).then_some(z as f64)
    }
}
