//! A simulated planar calibration target (a chessboard-like corner grid) and what a camera
//! pipeline makes of it: the arm stands at q, the true camera sees the true target, its corners
//! are projected into the image with seeded pixel noise, checked for visibility (inside the
//! image, within the depth range, printed side facing the camera, line of sight free in the
//! [`SimWorld`]: bin, table, arm links and tool), and `cam_T_target` is recovered by planar PnP:
//! a normalised DLT homography, its pose, then Gauss-Newton refinement of the reprojection error.
//!
//! Target frame: the corners lie in its z = 0 plane, z out of the printed face. Only corners are
//! observed (all of them, as a chessboard detector needs); the board itself is not put into the
//! world: a plane cannot hide its own front face, and the facing test covers its back.

use super::arm::SimArm;
use super::camera::CameraView;
use super::world::{gaussian, SimWorld};
use super::{vec_to_rapier, Owner, SimError};
use crate::spatial::Pose;
use nalgebra::{
    DMatrix, Matrix3, Point3, Rotation3, SMatrix, Translation3, UnitQuaternion, Vector2, Vector3,
    Vector6,
};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::Ray;

/// Where camera and target are (the truth of the simulation, world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TargetRig {
    /// Camera on the flange, target still.
    EyeInHand {
        flange_T_cam: Pose,
        world_T_target: Pose,
    },
    /// Camera fixed, target on the flange.
    EyeToHand {
        world_T_cam: Pose,
        flange_T_target: Pose,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObservationSettings {
    /// Pixel noise σ per image axis (px).
    pub noise_px: f64,
    /// Depth range of the camera (m).
    pub min_depth: f64,
    pub max_depth: f64,
    /// A corner counts as seen when nothing lies on the segment from the camera up to this far
    /// before it (m).
    pub occlusion_tolerance: f64,
    pub pnp: PnpSettings,
}

impl Default for ObservationSettings {
    fn default() -> Self {
        ObservationSettings {
            noise_px: 0.5,
            min_depth: 0.0,
            max_depth: 10.0,
            occlusion_tolerance: 0.001,
            pnp: PnpSettings::default(),
        }
    }
}

impl ObservationSettings {
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        if !(self.noise_px.is_finite() && self.noise_px >= 0.0) {
            p.push(format!("noise_px must be >= 0, got {}", self.noise_px));
        }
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
        p.extend(self.pnp.problems());
        p
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PnpSettings {
    pub max_iterations: usize,
    /// Stop when a step moves the pose less than this (rad and m, combined norm).
    pub step_tolerance: f64,
}

impl Default for PnpSettings {
    fn default() -> Self {
        PnpSettings {
            max_iterations: 30,
            step_tolerance: 1e-10,
        }
    }
}

impl PnpSettings {
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        if self.max_iterations == 0 {
            p.push("pnp.max_iterations must be at least 1".into());
        }
        if !(self.step_tolerance.is_finite() && self.step_tolerance > 0.0) {
            p.push(format!(
                "pnp.step_tolerance must be > 0, got {}",
                self.step_tolerance
            ));
        }
        p
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PnpStatus {
    Converged,
    MaxIterations,
    /// The points do not determine a pose (collinear, or the homography is singular).
    Degenerate,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PnpResult {
    pub status: PnpStatus,
    pub cam_T_target: Pose,
    /// Reprojection error of the refined pose, RMS over points (px).
    pub rms_px: f64,
    /// Reprojection error of the homography pose before refinement (px).
    pub initial_rms_px: f64,
    pub iterations: usize,
}

/// Why the target was not detected in one view (the first failing corner).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum Unseen {
    BackFacing,
    OutsideImage { corner: usize },
    OutOfDepthRange { corner: usize, depth_m: f64 },
    Occluded { corner: usize, by: String },
}

#[derive(Debug, Clone, PartialEq)]
pub struct TargetObservation {
    /// FK of the arm's configuration (what the robot reports).
    pub base_T_flange: Pose,
    /// The truth at this pose.
    pub world_T_cam: Pose,
    pub cam_T_target_true: Pose,
    /// Noisy corner pixels (empty when the target was not seen).
    pub pixels: Vec<[f64; 2]>,
    pub unseen: Option<Unseen>,
    /// Planar PnP on the noisy corners (None when not seen).
    pub estimate: Option<PnpResult>,
}

fn owner_name(o: Owner) -> String {
    match o {
        Owner::Bin => "bin".into(),
        Owner::Table => "table".into(),
        Owner::Ground => "ground".into(),
        Owner::Fixture => "fixture".into(),
        Owner::Object(i) => format!("object {i}"),
        Owner::RobotLink(i) => format!("robot link {i}"),
        Owner::Tool(i) => format!("tool part {i}"),
        Owner::Unknown => "unknown".into(),
    }
}

/// The arm moves to `q` (at rest), the world steps once so that the colliders follow, and the
/// camera observes the target's `corners` (target frame, z = 0).
#[allow(clippy::too_many_arguments)]
pub fn observe_target(
    world: &mut SimWorld,
    arm: &mut SimArm,
    camera: &CameraView,
    rig: &TargetRig,
    corners: &[Vector3<f64>],
    q: &[f64],
    s: &ObservationSettings,
    rng: &mut ChaCha8Rng,
) -> Result<TargetObservation, SimError> {
    super::world::invalid("calibration observation", s.problems())?;
    let mut p = camera.problems("camera");
    if corners.len() < 4 {
        p.push(format!("need at least 4 corners, got {}", corners.len()));
    }
    if corners
        .iter()
        .any(|c| c.z != 0.0 || !c.x.is_finite() || !c.y.is_finite())
    {
        p.push("corners must be finite and lie in the target's z = 0 plane".into());
    }
    super::world::invalid("calibration target", p)?;
    arm.set_configuration(world, q)?;
    world.step();
    let world_T_flange = arm.flange_pose(world);
    let base_T_flange = arm.base_T_flange(world);
    let (world_T_cam, world_T_target) = match rig {
        TargetRig::EyeInHand {
            flange_T_cam,
            world_T_target,
        } => (world_T_flange * flange_T_cam, *world_T_target),
        TargetRig::EyeToHand {
            world_T_cam,
            flange_T_target,
        } => (*world_T_cam, world_T_flange * flange_T_target),
    };
    let cam_T_target = world_T_cam.inverse() * world_T_target;
    let mut obs = TargetObservation {
        base_T_flange,
        world_T_cam,
        cam_T_target_true: cam_T_target,
        pixels: Vec::new(),
        unseen: None,
        estimate: None,
    };
    if (cam_T_target.inverse().translation.vector).z <= 0.0 {
        obs.unseen = Some(Unseen::BackFacing);
        return Ok(obs);
    }
    let origin = world_T_cam.translation.vector;
    let mut exact = Vec::with_capacity(corners.len());
    for (k, c) in corners.iter().enumerate() {
        let p_cam = cam_T_target * Point3::from(*c);
        if p_cam.z < s.min_depth || p_cam.z > s.max_depth {
            obs.unseen = Some(Unseen::OutOfDepthRange {
                corner: k,
                depth_m: p_cam.z,
            });
            return Ok(obs);
        }
        match camera.project(&p_cam.coords) {
            Some([u, v]) if camera.contains(u, v) => exact.push([u, v]),
            _ => {
                obs.unseen = Some(Unseen::OutsideImage { corner: k });
                return Ok(obs);
            }
        }
        let p_world = (world_T_target * Point3::from(*c)).coords;
        if let Some(by) = blocker(world, &origin, &p_world, s.occlusion_tolerance) {
            obs.unseen = Some(Unseen::Occluded { corner: k, by });
            return Ok(obs);
        }
    }
    // Noise after the visibility test: a detector finds the corners, then localises them.
    obs.pixels = exact
        .iter()
        .map(|[u, v]| {
            [
                u + s.noise_px * gaussian(rng),
                v + s.noise_px * gaussian(rng),
            ]
        })
        .collect();
    let xy: Vec<[f64; 2]> = corners.iter().map(|c| [c.x, c.y]).collect();
    obs.estimate = Some(planar_pnp(camera, &xy, &obs.pixels, &s.pnp)?);
    Ok(obs)
}

/// What blocks the segment from `origin` to `tolerance` before `p`, if anything.
fn blocker(
    world: &SimWorld,
    origin: &Vector3<f64>,
    p: &Vector3<f64>,
    tolerance: f64,
) -> Option<String> {
    let d = p - origin;
    let dist = d.norm();
    let free = dist - tolerance;
    if free <= 0.0 {
        return None;
    }
    let ray = Ray::new(vec_to_rapier(origin), vec_to_rapier(&(d / dist)));
    world
        .physics
        .query_pipeline()
        .cast_ray(&ray, free as f32, true)
        .map(|(h, _)| owner_name(world.owner(h)))
}

/// Homography `H` with `[u, v, 1]ᵀ ~ H [x, y, 1]ᵀ` from point pairs (normalised DLT: both sets
/// moved to their centroid and scaled to mean distance √2, then the SVD null vector). None for
/// fewer than 4 pairs or a degenerate set.
pub fn homography_dlt(from: &[[f64; 2]], to: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let n = from.len();
    if n < 4 || to.len() != n {
        return None;
    }
    let normaliser = |pts: &[[f64; 2]]| -> Option<Matrix3<f64>> {
        let c = pts
            .iter()
            .fold(Vector2::zeros(), |a, p| a + Vector2::new(p[0], p[1]))
            / n as f64;
        let mean = pts
            .iter()
            .map(|p| (Vector2::new(p[0], p[1]) - c).norm())
            .sum::<f64>()
            / n as f64;
        if mean.is_nan() || mean <= 1e-12 {
            return None;
        }
        let s = std::f64::consts::SQRT_2 / mean;
        Some(Matrix3::new(
            s,
            0.0,
            -s * c.x,
            0.0,
            s,
            -s * c.y,
            0.0,
            0.0,
            1.0,
        ))
    };
    let (ta, tb) = (normaliser(from)?, normaliser(to)?);
    let mut a = DMatrix::<f64>::zeros(2 * n, 9);
    for k in 0..n {
        let p = ta * Vector3::new(from[k][0], from[k][1], 1.0);
        let q = tb * Vector3::new(to[k][0], to[k][1], 1.0);
        let (x, y) = (p.x / p.z, p.y / p.z);
        let (u, v) = (q.x / q.z, q.y / q.z);
        let r = 2 * k;
        for (c, val) in [x, y, 1.0].iter().enumerate() {
            a[(r, c)] = -val;
            a[(r, 6 + c)] = u * val;
            a[(r + 1, 3 + c)] = -val;
            a[(r + 1, 6 + c)] = v * val;
        }
    }
    // The null vector of A is the eigenvector of AᵀA with the smallest eigenvalue.
    let ata = a.transpose() * &a;
    let eig = nalgebra::SymmetricEigen::new(ata);
    let (mut k_min, mut l_min) = (0, f64::INFINITY);
    for (k, l) in eig.eigenvalues.iter().enumerate() {
        if *l < l_min {
            l_min = *l;
            k_min = k;
        }
    }
    // A second (near-)null direction: the points are collinear or repeated.
    let mut sorted: Vec<f64> = eig.eigenvalues.iter().copied().collect();
    sorted.sort_by(f64::total_cmp);
    if sorted[1] <= 1e-12 * sorted[8].max(1e-300) {
        return None;
    }
    let h = eig.eigenvectors.column(k_min);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let tb_inv = tb.try_inverse()?;
    let hm = tb_inv * hn * ta;
    let scale = hm[(2, 2)];
    if scale.abs() > 1e-12 {
        Some(hm / scale)
    } else {
        Some(hm / hm.norm())
    }
}

fn reprojection(
    camera: &CameraView,
    cam_T_target: &Pose,
    xy: &[[f64; 2]],
    pixels: &[[f64; 2]],
) -> Option<f64> {
    let mut sum = 0.0;
    for (p, uv) in xy.iter().zip(pixels) {
        let pc = cam_T_target * Point3::new(p[0], p[1], 0.0);
        let [u, v] = camera.project(&pc.coords)?;
        sum += (u - uv[0]).powi(2) + (v - uv[1]).powi(2);
    }
    Some((sum / xy.len() as f64).sqrt())
}

/// Planar PnP: the pose of a plane (points `xy` at z = 0) from their pixels. A homography on
/// normalised image coordinates gives `[r1 r2 t]` up to scale (the scale from |r1| and |r2|,
/// the sign from points in front of the camera, R the nearest rotation to `[r1 r2 r1×r2]`);
/// Gauss-Newton on the pixel reprojection error then refines it (left perturbation
/// `R ← exp(ω) R`, `t ← exp(ω) t + v`). Errors only for malformed input.
pub fn planar_pnp(
    camera: &CameraView,
    xy: &[[f64; 2]],
    pixels: &[[f64; 2]],
    s: &PnpSettings,
) -> Result<PnpResult, SimError> {
    let mut p = camera.problems("camera");
    p.extend(s.problems());
    if xy.len() != pixels.len() {
        p.push(format!(
            "{} target points but {} pixels",
            xy.len(),
            pixels.len()
        ));
    }
    if xy.len() < 4 {
        p.push(format!(
            "planar PnP needs at least 4 points, got {}",
            xy.len()
        ));
    }
    if xy.iter().chain(pixels).flatten().any(|v| !v.is_finite()) {
        p.push("points and pixels must be finite".into());
    }
    super::world::invalid("planar PnP", p)?;
    let degenerate = PnpResult {
        status: PnpStatus::Degenerate,
        cam_T_target: Pose::identity(),
        rms_px: f64::INFINITY,
        initial_rms_px: f64::INFINITY,
        iterations: 0,
    };
    let normalised: Vec<[f64; 2]> = pixels
        .iter()
        .map(|[u, v]| [(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy])
        .collect();
    let Some(h) = homography_dlt(xy, &normalised) else {
        return Ok(degenerate);
    };
    let (h1, h2, h3) = (
        h.column(0).into_owned(),
        h.column(1).into_owned(),
        h.column(2).into_owned(),
    );
    let norm = 0.5 * (h1.norm() + h2.norm());
    if norm.is_nan() || norm <= 1e-12 {
        return Ok(degenerate);
    }
    // The target's points lie in front of the camera: t_z > 0 fixes the sign.
    let lambda = if h3.z >= 0.0 { 1.0 / norm } else { -1.0 / norm };
    let (r1, r2, t) = (h1 * lambda, h2 * lambda, h3 * lambda);
    let m = Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]);
    let svd = m.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Ok(degenerate);
    };
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        let mut u2 = u;
        u2.column_mut(2).neg_mut();
        r = u2 * vt;
    }
    let mut pose = Pose::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)),
    );
    let Some(initial_rms_px) = reprojection(camera, &pose, xy, pixels) else {
        return Ok(degenerate);
    };
    let mut rms = initial_rms_px;
    let mut status = PnpStatus::MaxIterations;
    let mut iterations = 0;
    for _ in 0..s.max_iterations {
        iterations += 1;
        let mut jtj = SMatrix::<f64, 6, 6>::zeros();
        let mut jtr = Vector6::<f64>::zeros();
        for (p, uv) in xy.iter().zip(pixels) {
            let pc = pose * Point3::new(p[0], p[1], 0.0);
            let (x, y, z) = (pc.x, pc.y, pc.z);
            if z <= 0.0 {
                return Ok(degenerate);
            }
            let res = [
                camera.fx * x / z + camera.cx - uv[0],
                camera.fy * y / z + camera.cy - uv[1],
            ];
            // d(u, v)/d(pc), then d(pc)/d(v, ω) = [I, −[pc]×].
            let du = Vector3::new(camera.fx / z, 0.0, -camera.fx * x / (z * z));
            let dv = Vector3::new(0.0, camera.fy / z, -camera.fy * y / (z * z));
            for (d, r) in [(du, res[0]), (dv, res[1])] {
                let rot = pc.coords.cross(&d);
                let row = Vector6::new(d.x, d.y, d.z, rot.x, rot.y, rot.z);
                jtj += row * row.transpose();
                jtr += row * r;
            }
        }
        let Some(step) = jtj.cholesky().map(|c| c.solve(&(-jtr))) else {
            return Ok(degenerate);
        };
        let dv = Vector3::new(step[0], step[1], step[2]);
        let dw = Vector3::new(step[3], step[4], step[5]);
        let turn = UnitQuaternion::from_scaled_axis(dw);
        let candidate = Pose::from_parts(
            Translation3::from(turn * pose.translation.vector + dv),
            turn * pose.rotation,
        );
        let Some(new_rms) = reprojection(camera, &candidate, xy, pixels) else {
            break;
        };
        if new_rms > rms * (1.0 + 1e-12) {
            // Gauss-Newton overshot at the minimum: keep the better pose and stop.
            status = PnpStatus::Converged;
            break;
        }
        pose = candidate;
        rms = new_rms;
        if step.norm() < s.step_tolerance.max(1e-15) {
            status = PnpStatus::Converged;
            break;
        }
    }
    Ok(PnpResult {
        status,
        cam_T_target: pose,
        rms_px: rms,
        initial_rms_px,
        iterations,
    })
}
