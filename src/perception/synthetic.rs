//! A seeded generator of perception input from known object poses: what a detector and an
//! RGB-D camera would report, with pixel noise, keypoint dropouts, depth noise and holes.
//!
//! Keypoints are the model's, projected with the pinhole camera; a keypoint is `visible` (2)
//! when its ray reaches it first, `occluded` (1) when something is in front, `not found` (0)
//! outside the image or after a dropout. Depth is ray cast against the objects' primitive
//! shapes and any static shapes (bin, table). `mask_area_ratio` is the visible over the
//! unoccluded pixel count of each object at depth resolution. Symmetric objects are reported
//! in the pose their symmetry makes equivalent that faces the camera (for axisymmetric bodies
//! the dynamic keypoints lie on the generatrix towards the camera, as in seed 000).

use super::camera::PinholeCamera;
use super::depth::{DepthFormat, DepthImage};
use super::input::{BBox, DepthSpec, Detection, PerceptionInput, NOT_FOUND, OCCLUDED, VISIBLE};
use super::model::{ObjectModel, ShapePrimitive};
use super::pose_spec::PoseSpec;
use crate::model::ShapeGeometry;
use crate::spatial::Pose;
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticSettings {
    pub seed: u64,
    /// Standard deviation of the keypoint pixel noise (px).
    pub pixel_noise_px: f64,
    /// Standard deviation of the depth noise (m).
    pub depth_noise_m: f64,
    /// Probability that a visible keypoint is not reported.
    pub keypoint_dropout: f64,
    /// Probability that a depth pixel is a hole.
    pub hole_probability: f64,
    /// Number of round holes (2-6 px radius) punched into the depth image.
    pub hole_blobs: usize,
    /// Depth outside [min_depth, max_depth] is not measured (m).
    pub min_depth: f64,
    pub max_depth: f64,
    /// Detection scores are drawn uniformly from this range.
    pub score_range: (f64, f64),
    /// A keypoint is occluded when something is this much nearer on its ray (m).
    pub occlusion_tolerance: f64,
    /// Also report camera-frame 3D keypoints (as if depth was looked up upstream).
    pub keypoints_cam: bool,
    /// Render a depth image.
    pub render_depth: bool,
}

impl Default for SyntheticSettings {
    fn default() -> Self {
        SyntheticSettings {
            seed: 0,
            pixel_noise_px: 1.0,
            depth_noise_m: 0.002,
            keypoint_dropout: 0.0,
            hole_probability: 0.0,
            hole_blobs: 0,
            min_depth: 0.0,
            max_depth: f64::INFINITY,
            score_range: (0.8, 1.0),
            occlusion_tolerance: 0.003,
            keypoints_cam: false,
            render_depth: true,
        }
    }
}

/// An object of the scene and its true pose.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneObject {
    pub id: u64,
    pub cam_T_object: Pose,
}

/// One true object as reported.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthObject {
    pub id: u64,
    /// The symmetry-equivalent pose facing the camera that the keypoints were made from.
    pub cam_T_object: Pose,
    /// Whether the object appears in the detections (some pixel visible, bbox centre inside).
    pub detected: bool,
    pub mask_area_ratio: f64,
    pub visible_keypoints: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticCapture {
    /// The detections; `depth` is None until [`SyntheticCapture::set_depth_file`].
    pub input: PerceptionInput,
    pub depth: Option<DepthImage>,
    pub depth_camera: PinholeCamera,
    pub truth: Vec<TruthObject>,
}

impl SyntheticCapture {
    /// Points the input at a depth file (written by the caller with the image of `self.depth`).
    pub fn set_depth_file(&mut self, path: &str, format: DepthFormat) {
        let colour = self.input.camera;
        let d = self.depth_camera;
        let same = d == colour;
        self.input.depth = Some(DepthSpec {
            path: path.to_string(),
            format,
            width: Some(d.width),
            height: Some(d.height),
            intrinsics: (!same).then(|| d.intrinsics()),
        });
    }

    /// Rounds the reported numbers (pixels to 1e-3 px, scores and ratios to 1e-3, 3D to
    /// 1e-5 m) so files stay readable.
    pub fn round_for_file(&mut self) {
        let r = |v: f64, s: f64| (v * s).round() / s;
        for o in &mut self.input.objects {
            o.score = r(o.score, 1e3);
            o.mask_area_ratio = r(o.mask_area_ratio, 1e3);
            for b in [
                &mut o.bbox.u_min,
                &mut o.bbox.v_min,
                &mut o.bbox.u_max,
                &mut o.bbox.v_max,
            ] {
                *b = r(*b, 1e3);
            }
            for k in &mut o.keypoints {
                k[0] = r(k[0], 1e3);
                k[1] = r(k[1], 1e3);
            }
            if let Some(kc) = &mut o.keypoints_cam {
                for p in kc.iter_mut().flatten() {
                    for v in p.iter_mut() {
                        *v = r(*v, 1e5);
                    }
                }
            }
        }
        if let Some(PoseSpec::PositionQuaternion {
            position,
            quaternion_xyzw,
        }) = &mut self.input.base_T_flange
        {
            // Keep the quaternion unit to well within 1e-6.
            for v in position.iter_mut() {
                *v = r(*v, 1e9);
            }
            for v in quaternion_xyzw.iter_mut() {
                *v = r(*v, 1e12);
            }
        }
    }
}

/// A standard normal sample (Box-Muller).
pub fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// Nearest hit `t > 0` of the ray `origin + t dir` with a primitive posed by `frame_T_shape`
/// (origin and dir in that frame).
pub fn raycast_primitive(
    shape: &ShapeGeometry,
    frame_T_shape: &Pose,
    origin: &Vector3<f64>,
    dir: &Vector3<f64>,
) -> Option<f64> {
    let inv = frame_T_shape.inverse();
    let o = (inv * Point3::from(*origin)).coords;
    let d = inv.rotation * dir;
    match shape {
        ShapeGeometry::Box { size } => {
            ray_box(&o, &d, &(Vector3::new(size[0], size[1], size[2]) * 0.5))
        }
        ShapeGeometry::Cylinder { radius, length } => ray_cylinder(&o, &d, *radius, 0.5 * length),
        ShapeGeometry::Sphere { radius } => ray_sphere(&o, &d, &Vector3::zeros(), *radius),
        ShapeGeometry::Capsule { radius, length } => {
            let h = 0.5 * length;
            let body = ray_cylinder_side(&o, &d, *radius, h);
            let a = ray_sphere(&o, &d, &Vector3::new(0.0, 0.0, h), *radius);
            let b = ray_sphere(&o, &d, &Vector3::new(0.0, 0.0, -h), *radius);
            [body, a, b].into_iter().flatten().min_by(f64::total_cmp)
        }
        ShapeGeometry::Mesh { .. } => None,
    }
}

fn ray_box(o: &Vector3<f64>, d: &Vector3<f64>, half: &Vector3<f64>) -> Option<f64> {
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for a in 0..3 {
        if d[a].abs() < 1e-15 {
            if o[a].abs() > half[a] {
                return None;
            }
            continue;
        }
        let (mut ta, mut tb) = ((-half[a] - o[a]) / d[a], (half[a] - o[a]) / d[a]);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        t0 = t0.max(ta);
        t1 = t1.min(tb);
        if t0 > t1 {
            return None;
        }
    }
    if t0 > 0.0 {
        Some(t0)
    } else if t1 > 0.0 {
        Some(t1)
    } else {
        None
    }
}

fn ray_sphere(o: &Vector3<f64>, d: &Vector3<f64>, c: &Vector3<f64>, r: f64) -> Option<f64> {
    let oc = o - c;
    let a = d.norm_squared();
    let b = oc.dot(d);
    let cc = oc.norm_squared() - r * r;
    let disc = b * b - a * cc;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    let t0 = (-b - s) / a;
    let t1 = (-b + s) / a;
    if t0 > 0.0 {
        Some(t0)
    } else if t1 > 0.0 {
        Some(t1)
    } else {
        None
    }
}

fn ray_cylinder_side(o: &Vector3<f64>, d: &Vector3<f64>, r: f64, h: f64) -> Option<f64> {
    let a = d.x * d.x + d.y * d.y;
    if a < 1e-18 {
        return None;
    }
    let b = o.x * d.x + o.y * d.y;
    let c = o.x * o.x + o.y * o.y - r * r;
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    [(-b - s) / a, (-b + s) / a]
        .into_iter()
        .filter(|&t| t > 0.0 && (o.z + t * d.z).abs() <= h)
        .min_by(f64::total_cmp)
}

fn ray_cylinder(o: &Vector3<f64>, d: &Vector3<f64>, r: f64, h: f64) -> Option<f64> {
    let side = ray_cylinder_side(o, d, r, h);
    let mut caps = None;
    if d.z.abs() > 1e-15 {
        for zc in [h, -h] {
            let t = (zc - o.z) / d.z;
            if t > 0.0 {
                let p = o + d * t;
                if p.x * p.x + p.y * p.y <= r * r {
                    caps = Some(caps.map_or(t, |c: f64| c.min(t)));
                }
            }
        }
    }
    [side, caps].into_iter().flatten().min_by(f64::total_cmp)
}

/// Points on the outline of a primitive (for bounding boxes), in its own frame.
fn outline_points(shape: &ShapeGeometry) -> Vec<Vector3<f64>> {
    let mut pts = Vec::new();
    let circle = |r: f64, z: f64, pts: &mut Vec<Vector3<f64>>| {
        for i in 0..24 {
            let a = i as f64 * std::f64::consts::TAU / 24.0;
            pts.push(Vector3::new(r * a.cos(), r * a.sin(), z));
        }
    };
    match shape {
        ShapeGeometry::Box { size } => {
            for i in 0..8 {
                pts.push(Vector3::new(
                    if i & 1 == 0 { -0.5 } else { 0.5 } * size[0],
                    if i & 2 == 0 { -0.5 } else { 0.5 } * size[1],
                    if i & 4 == 0 { -0.5 } else { 0.5 } * size[2],
                ));
            }
        }
        ShapeGeometry::Cylinder { radius, length } => {
            circle(*radius, 0.5 * length, &mut pts);
            circle(*radius, -0.5 * length, &mut pts);
        }
        ShapeGeometry::Capsule { radius, length } => {
            for z in [
                0.5 * length + radius,
                0.5 * length,
                -0.5 * length,
                -0.5 * length - radius,
            ] {
                circle(*radius, z, &mut pts);
            }
        }
        ShapeGeometry::Sphere { radius } => {
            for z in [-0.7, 0.0, 0.7] {
                circle(*radius, z * radius, &mut pts);
            }
        }
        ShapeGeometry::Mesh { .. } => {}
    }
    pts
}

fn bounding_sphere(shape: &ShapeGeometry) -> f64 {
    match shape {
        ShapeGeometry::Box { size } => {
            0.5 * (size[0].powi(2) + size[1].powi(2) + size[2].powi(2)).sqrt()
        }
        ShapeGeometry::Cylinder { radius, length } => {
            (radius * radius + 0.25 * length * length).sqrt()
        }
        ShapeGeometry::Capsule { radius, length } => radius + 0.5 * length,
        ShapeGeometry::Sphere { radius } => *radius,
        ShapeGeometry::Mesh { .. } => 0.0,
    }
}

struct Posed<'a> {
    shape: &'a ShapeGeometry,
    cam_T_shape: Pose,
    centre: Vector3<f64>,
    radius: f64,
}

fn posed<'a>(cam_T_object: &Pose, shapes: &'a [ShapePrimitive]) -> Vec<Posed<'a>> {
    shapes
        .iter()
        .map(|s| {
            let cam_T_shape = cam_T_object * s.object_T_shape;
            Posed {
                shape: &s.geometry,
                centre: cam_T_shape.translation.vector,
                radius: bounding_sphere(&s.geometry),
                cam_T_shape,
            }
        })
        .collect()
}

/// Nearest hit along `dir` (from the camera centre) with any of the posed primitives.
fn cast(prims: &[Posed], dir: &Vector3<f64>) -> Option<f64> {
    let mut best: Option<f64> = None;
    let dn = dir.norm();
    for p in prims {
        // Cull by bounding sphere: distance from the centre to the ray line.
        let along = p.centre.dot(dir) / dn;
        let perp2 = p.centre.norm_squared() - along * along;
        if perp2 > p.radius * p.radius || along + p.radius < 0.0 {
            continue;
        }
        if let Some(t) = raycast_primitive(p.shape, &p.cam_T_shape, &Vector3::zeros(), dir) {
            if best.is_none_or(|b| t < b) {
                best = Some(t);
            }
        }
    }
    best
}

/// Renders detections (and depth) of `objects` seen by `camera` (colour) and `depth_camera`
/// (same optical centre and axes; None = the colour camera). `statics` are posed in the camera
/// frame. The input carries `base_T_flange` when given.
pub fn render(
    model: &ObjectModel,
    camera: &PinholeCamera,
    depth_camera: Option<&PinholeCamera>,
    objects: &[SceneObject],
    statics: &[ShapePrimitive],
    base_T_flange: Option<&Pose>,
    s: &SyntheticSettings,
) -> SyntheticCapture {
    let mut rng = ChaCha8Rng::seed_from_u64(s.seed);
    let dcam = depth_camera.copied().unwrap_or(*camera);
    // Equivalent poses facing the camera.
    let truth_poses: Vec<Pose> = objects
        .iter()
        .map(|o| {
            let viewer = (o.cam_T_object.inverse() * Point3::origin()).coords;
            o.cam_T_object * model.facing_equivalent(&viewer)
        })
        .collect();
    let obj_prims: Vec<Vec<Posed>> = truth_poses.iter().map(|p| posed(p, &model.shape)).collect();
    let static_prims = posed(&Pose::identity(), statics);

    // Depth at depth resolution, with per-object visible and unoccluded pixel counts.
    let mut visible_px = vec![0usize; objects.len()];
    let mut full_px = vec![0usize; objects.len()];
    let mut depth = DepthImage::new_invalid(dcam.width as usize, dcam.height as usize);
    for row in 0..dcam.height as usize {
        for col in 0..dcam.width as usize {
            let dir = dcam.ray(col as f64, row as f64);
            let mut nearest: Option<(f64, Option<usize>)> =
                cast(&static_prims, &dir).map(|t| (t, None));
            for (k, prims) in obj_prims.iter().enumerate() {
                if let Some(t) = cast(prims, &dir) {
                    full_px[k] += 1;
                    if nearest.is_none_or(|(b, _)| t < b) {
                        nearest = Some((t, Some(k)));
                    }
                }
            }
            if let Some((t, who)) = nearest {
                if let Some(k) = who {
                    visible_px[k] += 1;
                }
                if s.render_depth {
                    depth.set(col, row, t as f32);
                }
            }
        }
    }
    if s.render_depth {
        for z in depth.data.iter_mut() {
            if z.is_finite() {
                let noisy = *z as f64 + s.depth_noise_m * gaussian(&mut rng);
                let hole = s.hole_probability > 0.0 && rng.random::<f64>() < s.hole_probability;
                *z = if hole || noisy < s.min_depth || noisy > s.max_depth || noisy <= 0.0 {
                    f32::NAN
                } else {
                    noisy as f32
                };
            }
        }
        for _ in 0..s.hole_blobs {
            let cx = rng.random_range(0..depth.width) as i64;
            let cy = rng.random_range(0..depth.height) as i64;
            let r: i64 = rng.random_range(2..=6);
            for y in (cy - r)..=(cy + r) {
                for x in (cx - r)..=(cx + r) {
                    if x >= 0 && y >= 0 && (x - cx).pow(2) + (y - cy).pow(2) <= r * r {
                        depth.set(x as usize, y as usize, f32::NAN);
                    }
                }
            }
        }
    }

    let all_prims: Vec<&Posed> = static_prims
        .iter()
        .chain(obj_prims.iter().flatten())
        .collect();
    let cast_all = |dir: &Vector3<f64>| -> Option<f64> {
        let mut best: Option<f64> = None;
        for p in &all_prims {
            if let Some(t) = raycast_primitive(p.shape, &p.cam_T_shape, &Vector3::zeros(), dir) {
                if best.is_none_or(|b| t < b) {
                    best = Some(t);
                }
            }
        }
        best
    };

    let mut detections = Vec::new();
    let mut truth = Vec::new();
    for (k, obj) in objects.iter().enumerate() {
        let pose = truth_poses[k];
        let ratio = if full_px[k] > 0 {
            visible_px[k] as f64 / full_px[k] as f64
        } else {
            0.0
        };
        // Bounding box of the object's outline in the colour image, clipped to the image.
        let mut bb = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for sp in &model.shape {
            for q in outline_points(&sp.geometry) {
                let p = pose * sp.object_T_shape * Point3::from(q);
                if let Some([u, v]) = camera.project(&p.coords) {
                    bb = [bb[0].min(u), bb[1].min(v), bb[2].max(u), bb[3].max(v)];
                }
            }
        }
        let lim = [
            -0.5,
            -0.5,
            camera.width as f64 - 0.51,
            camera.height as f64 - 0.51,
        ];
        let bbox = BBox {
            u_min: bb[0].max(lim[0]),
            v_min: bb[1].max(lim[1]),
            u_max: bb[2].min(lim[2]),
            v_max: bb[3].min(lim[3]),
        };
        let (uc, vc) = bbox.centre();
        let detected = visible_px[k] > 0
            && bbox.u_min < bbox.u_max
            && bbox.v_min < bbox.v_max
            && camera.contains(uc, vc);
        let mut keypoints = Vec::with_capacity(model.keypoints.len());
        let mut kcam = Vec::with_capacity(model.keypoints.len());
        for kp in &model.keypoints {
            let p = (pose * Point3::from(kp.position)).coords;
            let mut entry = [0.0, 0.0, NOT_FOUND as f64];
            let mut p3 = None;
            if let Some([u, v]) = camera.project(&p) {
                let (un, vn) = (
                    u + s.pixel_noise_px * gaussian(&mut rng),
                    v + s.pixel_noise_px * gaussian(&mut rng),
                );
                let dropped = s.keypoint_dropout > 0.0 && rng.random::<f64>() < s.keypoint_dropout;
                if camera.contains(u, v) && camera.contains(un, vn) && !dropped {
                    let dir = p / p.z;
                    let hidden = cast_all(&dir).is_some_and(|t| t < p.z - s.occlusion_tolerance);
                    entry = [un, vn, if hidden { OCCLUDED } else { VISIBLE } as f64];
                    if !hidden {
                        let z = p.z + s.depth_noise_m * gaussian(&mut rng);
                        p3 = Some({
                            let q = camera.back_project(un, vn, z);
                            [q.x, q.y, q.z]
                        });
                    }
                }
            }
            keypoints.push(entry);
            kcam.push(p3);
        }
        let n_vis = keypoints.iter().filter(|k| k[2] == VISIBLE as f64).count();
        truth.push(TruthObject {
            id: obj.id,
            cam_T_object: pose,
            detected,
            mask_area_ratio: ratio,
            visible_keypoints: n_vis,
        });
        if !detected {
            continue;
        }
        let score = rng.random_range(s.score_range.0..=s.score_range.1.max(s.score_range.0));
        detections.push(Detection {
            id: Some(obj.id),
            class: model.name.clone(),
            score,
            bbox,
            mask_area_ratio: ratio,
            keypoints,
            keypoints_cam: s.keypoints_cam.then_some(kcam),
        });
    }
    SyntheticCapture {
        input: PerceptionInput {
            camera: *camera,
            base_T_flange: base_T_flange.map(PoseSpec::from_pose),
            q: None,
            depth: None,
            objects: detections,
            review_attempt: 0,
        },
        depth: s.render_depth.then_some(depth),
        depth_camera: dcam,
        truth,
    }
}
