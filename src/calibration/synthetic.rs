//! Seeded synthetic calibration data with known truth: camera views of a checkerboard from a
//! spread of poses, Gaussian noise on the camera observations and robot poses, gross
//! detector errors (board flipped 180° in its plane, planar-PnP mirror pose) and degenerate
//! motion sets (every rotation about one axis). Used by the tests and the benchmarks, and
//! meant for the simulator's closed loop.

use super::{Dataset, Mode, Sample};
use crate::spatial::Pose;
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// Per-axis standard deviations of a pose perturbation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NoiseLevel {
    pub rotation_rad: f64,
    pub translation_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// Views spread over a cone around the board normal, with free roll.
    Spread,
    /// Every relative rotation is about one axis (the optical axis for eye in hand, the board
    /// normal for eye to hand) with translations in all directions.
    SingleAxis,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Corruption {
    /// The pattern's corners numbered from the opposite end: the pose turned 180° about the
    /// board normal through the board centre.
    Flip,
    /// The other planar-PnP minimum: the board tilt reflected about the line of sight to the
    /// board centre.
    Mirror,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticSettings {
    pub mode: Mode,
    pub n_samples: usize,
    pub seed: u64,
    /// Noise on `cam_T_target`, applied in the camera frame.
    pub camera_noise: NoiseLevel,
    /// Noise on `base_T_flange`, rotation in the flange frame, translation in the base frame.
    pub robot_noise: NoiseLevel,
    /// Fraction of samples corrupted, alternately flipped and mirrored.
    pub outlier_fraction: f64,
    pub motion: Motion,
    /// Width and height of the board (its origin is a corner, z points into the board).
    pub board_size_m: [f64; 2],
}

impl Default for SyntheticSettings {
    fn default() -> Self {
        SyntheticSettings {
            mode: Mode::EyeInHand,
            n_samples: 20,
            seed: 0,
            camera_noise: NoiseLevel::default(),
            robot_noise: NoiseLevel::default(),
            outlier_fraction: 0.0,
            motion: Motion::Spread,
            board_size_m: [0.2, 0.125],
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticData {
    pub mode: Mode,
    pub samples: Vec<Sample>,
    /// The true X (`flange_T_cam` or `base_T_cam`).
    pub X: Pose,
    /// The true target pose (`base_T_target` or `flange_T_target`).
    pub target: Pose,
    /// Corrupted samples, ascending by index.
    pub corrupted: Vec<(usize, Corruption)>,
    /// For [`Motion::SingleAxis`], the common rotation axis in X's parent frame.
    pub degenerate_axis: Option<Vector3<f64>>,
}

impl SyntheticData {
    pub fn dataset(&self) -> Dataset {
        Dataset {
            mode: Some(self.mode),
            samples: self.samples.clone(),
        }
    }

    pub fn corrupted_indices(&self) -> Vec<usize> {
        self.corrupted.iter().map(|c| c.0).collect()
    }
}

struct Gen(ChaCha8Rng);

impl Gen {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.0.random::<f64>()
    }

    fn gauss(&mut self) -> f64 {
        // Box-Muller; 1 - u keeps the logarithm finite.
        let u = 1.0 - self.0.random::<f64>();
        let v = self.0.random::<f64>();
        (-2.0 * u.ln()).sqrt() * (2.0 * PI * v).cos()
    }

    fn gauss3(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.gauss(), self.gauss(), self.gauss()) * sigma
    }

    fn unit(&mut self) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
            );
            let n = v.norm();
            if n > 1e-3 && n <= 1.0 {
                return v / n;
            }
        }
    }

    fn box3(&mut self, half: f64) -> Vector3<f64> {
        Vector3::new(
            self.uniform(-half, half),
            self.uniform(-half, half),
            self.uniform(-half, half),
        )
    }

    /// A rotation by an angle uniform in `[0, max]` about a random axis.
    fn tilt(&mut self, max: f64) -> UnitQuaternion<f64> {
        let axis = self.unit();
        UnitQuaternion::from_scaled_axis(axis * self.uniform(0.0, max))
    }

    /// A unit vector at an angle in `[lo, hi]` from `axis`, at a random azimuth.
    fn in_cone(&mut self, axis: &Vector3<f64>, lo: f64, hi: f64) -> Vector3<f64> {
        let perp = any_perpendicular(axis);
        let az = self.uniform(-PI, PI);
        let tilt_axis = UnitQuaternion::from_axis_angle(&Unit::new_normalize(*axis), az) * perp;
        UnitQuaternion::from_scaled_axis(tilt_axis * self.uniform(lo, hi)) * axis
    }
}

fn any_perpendicular(v: &Vector3<f64>) -> Vector3<f64> {
    let other = if v.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    v.cross(&other).normalize()
}

/// Rotation whose z axis is `z`, with x as close as possible to `x_hint`.
fn frame_from_z(z: &Vector3<f64>, x_hint: &Vector3<f64>) -> UnitQuaternion<f64> {
    let z = z.normalize();
    let mut x = x_hint - z * z.dot(x_hint);
    if x.norm() < 1e-6 {
        x = any_perpendicular(&z);
    }
    let x = x.normalize();
    let y = z.cross(&x);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_basis_unchecked(&[x, y, z]))
}

fn rot_about_point(center: &Vector3<f64>, rot: UnitQuaternion<f64>) -> Pose {
    Translation3::from(*center)
        * Isometry3::from_parts(Translation3::identity(), rot)
        * Translation3::from(-center)
}

/// The planar-PnP mirror of `cam_T_target`: the board tilt reflected about the ray to the
/// board centre `center` (target frame).
pub fn mirror_pose(cam_T_target: &Pose, center: &Vector3<f64>) -> Pose {
    let c = (cam_T_target * Point3::from(*center)).coords;
    let v = c.normalize();
    let z_b = cam_T_target.rotation * Vector3::z();
    let axis = z_b.cross(&v);
    if axis.norm() < 1e-12 {
        return *cam_T_target;
    }
    let theta = z_b.angle(&v);
    let r = UnitQuaternion::from_scaled_axis(axis.normalize() * 2.0 * theta);
    rot_about_point(&c, r) * cam_T_target
}

/// `cam_T_target` with the board turned 180° in its plane about its centre.
pub fn flipped_pose(cam_T_target: &Pose, center: &Vector3<f64>) -> Pose {
    cam_T_target
        * rot_about_point(
            center,
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI),
        )
}

pub fn generate(s: &SyntheticSettings) -> SyntheticData {
    let mut g = Gen(ChaCha8Rng::seed_from_u64(s.seed));
    let n = s.n_samples;
    let center = Vector3::new(0.5 * s.board_size_m[0], 0.5 * s.board_size_m[1], 0.0);

    // Which samples are corrupted, chosen first so mirror samples can get a clear tilt.
    let n_bad = ((s.outlier_fraction * n as f64).round() as usize).min(n);
    let mut order: Vec<usize> = (0..n).collect();
    for i in 0..n_bad {
        let j = i + (g.0.random_range(0..n - i));
        order.swap(i, j);
    }
    let mut corrupted: Vec<(usize, Corruption)> = order[..n_bad]
        .iter()
        .enumerate()
        .map(|(k, &i)| {
            (
                i,
                if k % 2 == 0 {
                    Corruption::Flip
                } else {
                    Corruption::Mirror
                },
            )
        })
        .collect();
    corrupted.sort_by_key(|c| c.0);
    let kind_of = |i: usize| corrupted.iter().find(|c| c.0 == i).map(|c| c.1);
    // A mirror sample needs a tilt of at least 15° or its mirror is barely wrong.
    let min_tilt = |i: usize| {
        if kind_of(i) == Some(Corruption::Mirror) {
            15f64
        } else {
            5f64
        }
        .to_radians()
    };
    let max_tilt = 40f64.to_radians();

    let (X, target, truth_B, degenerate_axis): (Pose, Pose, Vec<Pose>, Option<Vector3<f64>>) =
        match s.mode {
            Mode::EyeInHand => {
                let flange_T_cam = Isometry3::from_parts(
                    Translation3::from(Vector3::new(0.06, -0.04, 0.09) + g.box3(0.02)),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), g.uniform(-PI, PI))
                        * g.tilt(0.25),
                );
                let base_T_target = Isometry3::from_parts(
                    Translation3::new(
                        0.55 + g.uniform(-0.1, 0.1),
                        g.uniform(-0.1, 0.1),
                        g.uniform(0.0, 0.04),
                    ),
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI)
                        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), g.uniform(-PI, PI)),
                );
                let board_centre = (base_T_target * Point3::from(center)).coords;
                let outward = -(base_T_target.rotation * Vector3::z());
                let view = |g: &mut Gen, lo: f64| {
                    let d = g.in_cone(&outward, lo, max_tilt);
                    let pos = board_centre + d * g.uniform(0.35, 0.65);
                    let look = board_centre + g.box3(0.02);
                    let z = (look - pos).normalize();
                    let base_rot = frame_from_z(&z, &Vector3::x());
                    let roll = UnitQuaternion::from_axis_angle(
                        &Vector3::z_axis(),
                        g.uniform(-100f64, 100f64).to_radians(),
                    );
                    Isometry3::from_parts(Translation3::from(pos), base_rot * roll)
                };
                let (base_T_cams, axis) = match s.motion {
                    Motion::Spread => (
                        (0..n)
                            .map(|i| view(&mut g, min_tilt(i)))
                            .collect::<Vec<_>>(),
                        None,
                    ),
                    Motion::SingleAxis => {
                        let nominal = view(&mut g, 20f64.to_radians());
                        let cams = (0..n)
                            .map(|_| {
                                let spin = UnitQuaternion::from_axis_angle(
                                    &Vector3::z_axis(),
                                    g.uniform(-60f64, 60f64).to_radians(),
                                );
                                Translation3::from(g.box3(0.05))
                                    * nominal
                                    * Isometry3::from_parts(Translation3::identity(), spin)
                            })
                            .collect();
                        (cams, Some(flange_T_cam.rotation * Vector3::z()))
                    }
                };
                let B = base_T_cams
                    .iter()
                    .map(|c| c.inverse() * base_T_target)
                    .collect();
                (flange_T_cam, base_T_target, B, axis)
            }
            Mode::EyeToHand => {
                let base_T_cam = Isometry3::from_parts(
                    Translation3::from(Vector3::new(0.6, 0.0, 0.9) + g.box3(0.05)),
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI)
                        * g.tilt(0.25)
                        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), g.uniform(-PI, PI)),
                );
                let flange_T_target = Isometry3::from_parts(
                    Translation3::from(Vector3::new(0.0, 0.0, 0.06) + g.box3(0.03)),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), g.uniform(-PI, PI))
                        * g.tilt(0.3),
                );
                let view = |g: &mut Gen, lo: f64| {
                    let ray = g.in_cone(&Vector3::z(), 0.0, 15f64.to_radians());
                    let p = ray * g.uniform(0.45, 0.75);
                    let z_b = g.in_cone(&ray, lo, max_tilt);
                    let roll = g.uniform(-PI, PI);
                    let rot = UnitQuaternion::from_axis_angle(&Unit::new_normalize(z_b), roll)
                        * frame_from_z(&z_b, &Vector3::x());
                    Isometry3::from_parts(Translation3::from(p - rot * center), rot)
                };
                let (B, axis) = match s.motion {
                    Motion::Spread => (
                        (0..n)
                            .map(|i| view(&mut g, min_tilt(i)))
                            .collect::<Vec<_>>(),
                        None,
                    ),
                    Motion::SingleAxis => {
                        let nominal = view(&mut g, 20f64.to_radians());
                        let B = (0..n)
                            .map(|_| {
                                let spin = UnitQuaternion::from_axis_angle(
                                    &Vector3::z_axis(),
                                    g.uniform(-60f64, 60f64).to_radians(),
                                );
                                Translation3::from(g.box3(0.05))
                                    * nominal
                                    * rot_about_point(&center, spin)
                            })
                            .collect();
                        (
                            B,
                            Some(base_T_cam.rotation * nominal.rotation * Vector3::z()),
                        )
                    }
                };
                (base_T_cam, flange_T_target, B, axis)
            }
        };

    let mut samples = Vec::with_capacity(n);
    for (i, b_true) in truth_B.iter().enumerate() {
        // P_i X B_i = Z gives the robot pose of each observation.
        let base_T_flange = match s.mode {
            Mode::EyeInHand => target * b_true.inverse() * X.inverse(),
            Mode::EyeToHand => X * b_true * target.inverse(),
        };
        let rn = g.gauss3(s.robot_noise.rotation_rad);
        let tn = g.gauss3(s.robot_noise.translation_m);
        let base_T_flange = Isometry3::from_parts(
            Translation3::from(base_T_flange.translation.vector + tn),
            base_T_flange.rotation * UnitQuaternion::from_scaled_axis(rn),
        );
        let rn = g.gauss3(s.camera_noise.rotation_rad);
        let tn = g.gauss3(s.camera_noise.translation_m);
        let mut cam_T_target = Isometry3::from_parts(
            Translation3::from(b_true.translation.vector + tn),
            UnitQuaternion::from_scaled_axis(rn) * b_true.rotation,
        );
        match kind_of(i) {
            Some(Corruption::Flip) => cam_T_target = flipped_pose(&cam_T_target, &center),
            Some(Corruption::Mirror) => cam_T_target = mirror_pose(&cam_T_target, &center),
            None => {}
        }
        samples.push(Sample {
            base_T_flange,
            cam_T_target,
        });
    }
    SyntheticData {
        mode: s.mode,
        samples,
        X,
        target,
        corrupted,
        degenerate_axis,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_free_samples_satisfy_the_model_and_corruptions_are_gross() {
        for mode in [Mode::EyeInHand, Mode::EyeToHand] {
            let d = generate(&SyntheticSettings {
                mode,
                outlier_fraction: 0.2,
                ..Default::default()
            });
            assert_eq!(d.corrupted.len(), 4);
            for (i, s) in d.samples.iter().enumerate() {
                let p = mode.robot_term(&s.base_T_flange);
                let z = p * d.X * s.cam_T_target;
                let angle = z.rotation.angle_to(&d.target.rotation);
                let dist = (z.translation.vector - d.target.translation.vector).norm();
                if d.corrupted_indices().contains(&i) {
                    assert!(angle > 20f64.to_radians(), "{mode:?} sample {i}: {angle}");
                } else {
                    assert!(
                        angle < 1e-12 && dist < 1e-12,
                        "{mode:?} sample {i}: {angle} {dist}"
                    );
                }
                assert!(
                    s.cam_T_target.translation.z > 0.2,
                    "target in front of the camera"
                );
            }
        }
    }

    #[test]
    fn mirror_keeps_the_board_centre_and_reflects_the_tilt() {
        let c = Vector3::new(0.1, 0.05, 0.0);
        let b = Isometry3::from_parts(
            Translation3::new(0.05, -0.02, 0.5),
            UnitQuaternion::from_euler_angles(0.4, -0.2, 0.3),
        );
        let m = mirror_pose(&b, &c);
        let (pc, mc) = (b * Point3::from(c), m * Point3::from(c));
        assert!((pc - mc).norm() < 1e-12);
        let v = pc.coords.normalize();
        let (zb, zm) = (b.rotation * Vector3::z(), m.rotation * Vector3::z());
        assert!((zb.angle(&v) - zm.angle(&v)).abs() < 1e-12);
        assert!((zb.cross(&v).normalize() + zm.cross(&v).normalize()).norm() < 1e-9);
    }
}
