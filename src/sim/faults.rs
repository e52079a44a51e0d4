//! Fault injection for the simulated cell: every fault configurable, seeded, off by default.
//!
//! A [`FaultConfig`] is read from TOML (`pickcell sim --faults FILE`; examples in
//! `tests/data/faults/`). Every section is optional and every key defaults to "off"; unknown
//! keys are rejected and every problem is reported at once with its key path (the approach of
//! `cell::config`: each key is merged into the defaults on its own, then the values are checked
//! together).
//!
//! A [`FaultInjector`] applies it with one seed. Each fault class draws from its own ChaCha8
//! stream (same seed, stream = the class), so turning one fault on does not change what another
//! injects; same seed and same calls ⇒ same corruption. The controller (or the simulated cell's
//! I/O) calls it at these points:
//! - [`FaultInjector::believed_cell`] once: the cell the controller plans with, its camera
//!   mount (`flange_T_cam` or `base_T_cam`) off by the constant hand-eye error, while the sim
//!   camera keeps the true mount;
//! - [`FaultInjector::apply_torque_saturation`] once, after building the arm;
//! - [`FaultInjector::read_encoders`] on every joint reading handed to the controller;
//! - [`FaultInjector::corrupt_perception`] on every perception call: dropout (no detections),
//!   garbage (one detection made invalid: the perception layer must reject the call), keypoint
//!   noise and outliers, missing keypoints, depth noise and holes, in that order;
//! - [`FaultInjector::slip`] when a lift starts: whether, when and how hard the grasp slips
//!   ([`SlipEvent::apply`] lowers the finger force or breaks the suction seal).
//!
//! Everything injected is counted in [`FaultStats`] (serialisable, for the report).

use super::arm::SimArm;
use super::world::{gaussian, SimWorld};
use super::SimError;
use crate::cell::Cell;
use crate::perception::input::BBox;
use crate::perception::{CameraMount, DepthImage, Detection, PerceptionInput};
use crate::spatial::Pose;
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use toml::{Table, Value};

/// Extra keypoint pixel noise and outliers, on top of the camera's own ([`super::CaptureNoise`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KeypointNoiseFault {
    /// Gaussian σ per axis (px).
    pub std_px: f64,
    /// Probability that a found keypoint is an outlier, moved uniformly up to `outlier_px` in u
    /// and v. A keypoint pushed out of the image is reported not found.
    pub outlier_probability: f64,
    pub outlier_px: f64,
}

impl Default for KeypointNoiseFault {
    fn default() -> Self {
        KeypointNoiseFault {
            std_px: 0.0,
            outlier_probability: 0.0,
            outlier_px: 50.0,
        }
    }
}

/// Found keypoints reported not found ([0, 0, 0]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MissingKeypointsFault {
    pub probability: f64,
}

/// Extra depth noise σ = `std` + `std_quadratic` z² (m) and holes (NaN) on valid pixels.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthNoiseFault {
    pub std: f64,
    pub std_quadratic: f64,
    pub hole_probability: f64,
}

/// A constant hand-eye error: the controller believes `flange_T_cam · offset` (eye-in-hand) or
/// `base_T_cam · offset` (fixed camera), `offset` = `cam_T_believed` built from `translation`
/// (m) and the rotation vector `rotation` (rad), both in the camera frame, then composed with a
/// seeded offset of length `random_translation` (m) and angle `random_rotation` (rad) in
/// uniformly random directions.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HandEyeFault {
    pub translation: [f64; 3],
    pub rotation: [f64; 3],
    pub random_translation: f64,
    pub random_rotation: f64,
}

/// Gaussian noise on every joint reading handed to the controller (σ in rad, or m).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EncoderNoiseFault {
    pub std: f64,
}

/// Motor torque saturation: the effort limits of `joints` (indices; empty = all) scaled by
/// `effort_scale` in (0, 1]. Only the multibody arm has motors to saturate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TorqueSaturationFault {
    pub effort_scale: f64,
    pub joints: Vec<usize>,
}

impl Default for TorqueSaturationFault {
    fn default() -> Self {
        TorqueSaturationFault {
            effort_scale: 1.0,
            joints: Vec::new(),
        }
    }
}

/// Object slip: with `probability` per lift, at a uniformly random moment of the lift, the
/// parallel jaw's squeeze force drops to `force_scale` × its force (a worn pad, a slippery
/// part), or the suction seal breaks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlipFault {
    pub probability: f64,
    pub force_scale: f64,
}

impl Default for SlipFault {
    fn default() -> Self {
        SlipFault {
            probability: 0.0,
            force_scale: 0.02,
        }
    }
}

/// A perception call that returns no detections at all.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DropoutFault {
    pub probability: f64,
}

/// Ways a detector's output can be garbage. Each makes the input invalid for the perception
/// layer, which must reject it with an error naming the field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GarbageKind {
    /// A visible keypoint at (NaN, NaN).
    NanKeypoint,
    /// A visible keypoint outside the image.
    OutOfImageKeypoint,
    /// A score outside [0, 1] (negative, huge, NaN or infinite).
    AbsurdScore,
    /// One keypoint too many or too few.
    WrongKeypointCount,
    /// A box with a NaN corner.
    NanBbox,
    /// A visibility flag other than 0, 1, 2.
    BadVisibility,
    /// Two detections with the same id.
    DuplicateId,
}

impl GarbageKind {
    pub const ALL: [GarbageKind; 7] = [
        GarbageKind::NanKeypoint,
        GarbageKind::OutOfImageKeypoint,
        GarbageKind::AbsurdScore,
        GarbageKind::WrongKeypointCount,
        GarbageKind::NanBbox,
        GarbageKind::BadVisibility,
        GarbageKind::DuplicateId,
    ];

    pub fn name(&self) -> &'static str {
        match self {
            GarbageKind::NanKeypoint => "nan_keypoint",
            GarbageKind::OutOfImageKeypoint => "out_of_image_keypoint",
            GarbageKind::AbsurdScore => "absurd_score",
            GarbageKind::WrongKeypointCount => "wrong_keypoint_count",
            GarbageKind::NanBbox => "nan_bbox",
            GarbageKind::BadVisibility => "bad_visibility",
            GarbageKind::DuplicateId => "duplicate_id",
        }
    }
}

/// A perception call that returns garbage: with `probability`, one of `kinds` (uniformly).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GarbageFault {
    pub probability: f64,
    pub kinds: Vec<GarbageKind>,
}

impl Default for GarbageFault {
    fn default() -> Self {
        GarbageFault {
            probability: 0.0,
            kinds: GarbageKind::ALL.to_vec(),
        }
    }
}

/// Every fault of the simulated cell; the default injects nothing.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FaultConfig {
    pub keypoint_noise: KeypointNoiseFault,
    pub missing_keypoints: MissingKeypointsFault,
    pub depth_noise: DepthNoiseFault,
    pub hand_eye: HandEyeFault,
    pub encoder_noise: EncoderNoiseFault,
    pub torque_saturation: TorqueSaturationFault,
    pub slip: SlipFault,
    pub perception_dropout: DropoutFault,
    pub perception_garbage: GarbageFault,
}

/// The sections of a faults file, in file order.
pub const FAULT_SECTIONS: [&str; 9] = [
    "keypoint_noise",
    "missing_keypoints",
    "depth_noise",
    "hand_eye",
    "encoder_noise",
    "torque_saturation",
    "slip",
    "perception_dropout",
    "perception_garbage",
];

fn one_line(e: impl std::fmt::Display) -> String {
    e.to_string()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

/// Reads section `key` of `root` into `T`'s defaults key by key, so every bad or unknown key
/// gives its own problem (as `cell::config` does for its settings tables). The good keys are
/// kept, so their values are still checked.
fn section<T: DeserializeOwned + Serialize + Default>(
    p: &mut Vec<String>,
    root: &Table,
    key: &str,
) -> T {
    let Some(v) = root.get(key) else {
        return T::default();
    };
    let Value::Table(user) = v else {
        p.push(format!("{key}: expected a table, got {}", v.type_str()));
        return T::default();
    };
    let defaults = match Value::try_from(T::default()) {
        Ok(Value::Table(t)) => t,
        _ => Table::new(),
    };
    let mut merged = defaults.clone();
    for (k, val) in user {
        let mut one = defaults.clone();
        one.insert(k.clone(), val.clone());
        match Value::Table(one).try_into::<T>() {
            Ok(_) => {
                merged.insert(k.clone(), val.clone());
            }
            Err(e) => {
                let msg = one_line(e);
                if msg.contains("unknown field") {
                    p.push(format!("{key}.{k}: unknown key ({msg})"));
                } else {
                    p.push(format!("{key}.{k}: {msg}"));
                }
            }
        }
    }
    match Value::Table(merged).try_into::<T>() {
        Ok(t) => t,
        Err(e) => {
            p.push(format!("{key}: {}", one_line(e)));
            T::default()
        }
    }
}

fn probability(p: &mut Vec<String>, name: &str, v: f64) {
    if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
        p.push(format!("{name}: must be a probability in [0, 1], got {v}"));
    }
}

fn non_negative(p: &mut Vec<String>, name: &str, v: f64) {
    if !(v.is_finite() && v >= 0.0) {
        p.push(format!("{name}: must be finite and >= 0, got {v}"));
    }
}

impl FaultConfig {
    /// Reads a faults file.
    pub fn load(path: &Path) -> Result<FaultConfig, SimError> {
        let text = std::fs::read_to_string(path).map_err(|e| SimError::Invalid {
            what: format!("faults file {}", path.display()),
            problems: vec![format!("cannot read: {e}")],
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses faults TOML; `origin` names it in the error.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<FaultConfig, SimError> {
        let fail = |problems: Vec<String>| SimError::Invalid {
            what: format!("faults file {origin}"),
            problems,
        };
        let root: Table = text
            .parse()
            .map_err(|e: toml::de::Error| fail(vec![e.to_string().trim_end().to_string()]))?;
        let mut p = Vec::new();
        for k in root.keys() {
            if !FAULT_SECTIONS.contains(&k.as_str()) {
                p.push(format!(
                    "{k}: unknown key (expected one of: {})",
                    FAULT_SECTIONS.join(", ")
                ));
            }
        }
        let c = FaultConfig {
            keypoint_noise: section(&mut p, &root, "keypoint_noise"),
            missing_keypoints: section(&mut p, &root, "missing_keypoints"),
            depth_noise: section(&mut p, &root, "depth_noise"),
            hand_eye: section(&mut p, &root, "hand_eye"),
            encoder_noise: section(&mut p, &root, "encoder_noise"),
            torque_saturation: section(&mut p, &root, "torque_saturation"),
            slip: section(&mut p, &root, "slip"),
            perception_dropout: section(&mut p, &root, "perception_dropout"),
            perception_garbage: section(&mut p, &root, "perception_garbage"),
        };
        // Keys that failed to parse stay at their defaults; the rest are checked too.
        p.extend(c.problems());
        if p.is_empty() {
            Ok(c)
        } else {
            Err(fail(p))
        }
    }

    /// Every problem with the values, each with its key path.
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        let k = &self.keypoint_noise;
        non_negative(&mut p, "keypoint_noise.std_px", k.std_px);
        probability(
            &mut p,
            "keypoint_noise.outlier_probability",
            k.outlier_probability,
        );
        non_negative(&mut p, "keypoint_noise.outlier_px", k.outlier_px);
        probability(
            &mut p,
            "missing_keypoints.probability",
            self.missing_keypoints.probability,
        );
        let d = &self.depth_noise;
        non_negative(&mut p, "depth_noise.std", d.std);
        non_negative(&mut p, "depth_noise.std_quadratic", d.std_quadratic);
        probability(&mut p, "depth_noise.hole_probability", d.hole_probability);
        let h = &self.hand_eye;
        if !h.translation.iter().all(|v| v.is_finite()) {
            p.push(format!(
                "hand_eye.translation: must be finite, got {:?}",
                h.translation
            ));
        }
        let r = Vector3::from(h.rotation);
        if !(r.iter().all(|v| v.is_finite()) && r.norm() < std::f64::consts::PI) {
            p.push(format!(
                "hand_eye.rotation: a rotation vector shorter than pi rad, got {:?}",
                h.rotation
            ));
        }
        non_negative(&mut p, "hand_eye.random_translation", h.random_translation);
        if !(h.random_rotation.is_finite()
            && (0.0..std::f64::consts::PI).contains(&h.random_rotation))
        {
            p.push(format!(
                "hand_eye.random_rotation: must be in [0, pi) rad, got {}",
                h.random_rotation
            ));
        }
        non_negative(&mut p, "encoder_noise.std", self.encoder_noise.std);
        let t = &self.torque_saturation;
        if !(t.effort_scale.is_finite() && t.effort_scale > 0.0 && t.effort_scale <= 1.0) {
            p.push(format!(
                "torque_saturation.effort_scale: must be in (0, 1], got {}",
                t.effort_scale
            ));
        }
        for (i, j) in t.joints.iter().enumerate() {
            if t.joints[..i].contains(j) {
                p.push(format!(
                    "torque_saturation.joints[{i}]: joint {j} is listed twice"
                ));
            }
        }
        probability(&mut p, "slip.probability", self.slip.probability);
        let f = self.slip.force_scale;
        if !(f.is_finite() && f > 0.0 && f <= 1.0) {
            p.push(format!("slip.force_scale: must be in (0, 1], got {f}"));
        }
        probability(
            &mut p,
            "perception_dropout.probability",
            self.perception_dropout.probability,
        );
        let g = &self.perception_garbage;
        probability(&mut p, "perception_garbage.probability", g.probability);
        if g.probability > 0.0 && g.kinds.is_empty() {
            p.push("perception_garbage.kinds: give at least one kind when probability > 0".into());
        }
        p
    }

    pub fn validate(&self) -> Result<(), SimError> {
        let p = self.problems();
        if p.is_empty() {
            Ok(())
        } else {
            Err(SimError::Invalid {
                what: "fault config".into(),
                problems: p,
            })
        }
    }

    /// Names of the sections that inject something.
    pub fn active(&self) -> Vec<&'static str> {
        let k = &self.keypoint_noise;
        let d = &self.depth_noise;
        let h = &self.hand_eye;
        let on = [
            k.std_px > 0.0 || k.outlier_probability > 0.0,
            self.missing_keypoints.probability > 0.0,
            d.std > 0.0 || d.std_quadratic > 0.0 || d.hole_probability > 0.0,
            h.translation.iter().any(|v| *v != 0.0)
                || h.rotation.iter().any(|v| *v != 0.0)
                || h.random_translation > 0.0
                || h.random_rotation > 0.0,
            self.encoder_noise.std > 0.0,
            self.torque_saturation.effort_scale < 1.0,
            self.slip.probability > 0.0,
            self.perception_dropout.probability > 0.0,
            self.perception_garbage.probability > 0.0,
        ];
        FAULT_SECTIONS
            .iter()
            .zip(on)
            .filter(|(_, on)| *on)
            .map(|(n, _)| *n)
            .collect()
    }
}

/// What was injected, counted over the injector's life.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FaultStats {
    pub perception_calls: u64,
    /// Calls returned with no detections.
    pub dropouts: u64,
    /// Calls made garbage, by kind.
    pub garbage: BTreeMap<String, u64>,
    /// Found keypoints that got extra pixel noise.
    pub keypoints_noised: u64,
    pub keypoint_outliers: u64,
    /// Keypoints the noise or an outlier moved out of the image (reported not found).
    pub keypoints_pushed_out: u64,
    /// Found keypoints removed by `missing_keypoints`.
    pub keypoints_removed: u64,
    pub depth_pixels_noised: u64,
    pub depth_holes: u64,
    /// The constant hand-eye error: translation (m) and rotation angle (rad).
    pub hand_eye_translation: f64,
    pub hand_eye_rotation: f64,
    pub encoder_reads: u64,
    /// Largest encoder error injected (rad or m).
    pub max_encoder_error: f64,
    /// Effort scale applied to the arm (None: not applied).
    pub effort_scale: Option<f64>,
    pub saturated_joints: Vec<usize>,
    /// Lifts asked about, and slips injected.
    pub lifts: u64,
    pub slips: u64,
}

impl FaultStats {
    /// Adds another injector's counts (episode totals); the hand-eye error and effort scale
    /// keep the largest.
    pub fn accumulate(&mut self, o: &FaultStats) {
        self.perception_calls += o.perception_calls;
        self.dropouts += o.dropouts;
        for (k, v) in &o.garbage {
            *self.garbage.entry(k.clone()).or_default() += v;
        }
        self.keypoints_noised += o.keypoints_noised;
        self.keypoint_outliers += o.keypoint_outliers;
        self.keypoints_pushed_out += o.keypoints_pushed_out;
        self.keypoints_removed += o.keypoints_removed;
        self.depth_pixels_noised += o.depth_pixels_noised;
        self.depth_holes += o.depth_holes;
        self.hand_eye_translation = self.hand_eye_translation.max(o.hand_eye_translation);
        self.hand_eye_rotation = self.hand_eye_rotation.max(o.hand_eye_rotation);
        self.encoder_reads += o.encoder_reads;
        self.max_encoder_error = self.max_encoder_error.max(o.max_encoder_error);
        self.effort_scale = match (self.effort_scale, o.effort_scale) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        for j in &o.saturated_joints {
            if !self.saturated_joints.contains(j) {
                self.saturated_joints.push(*j);
            }
        }
        self.lifts += o.lifts;
        self.slips += o.slips;
    }
}

/// What one [`FaultInjector::corrupt_perception`] call did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PerceptionFaults {
    pub dropout: bool,
    pub garbage: Option<GarbageKind>,
    pub keypoints_noised: u64,
    pub keypoint_outliers: u64,
    pub keypoints_pushed_out: u64,
    pub keypoints_removed: u64,
    pub depth_pixels_noised: u64,
    pub depth_holes: u64,
}

/// A slip to inject during one lift.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SlipEvent {
    /// Time into the lift at which it happens (s).
    pub at: f64,
    /// Parallel jaw: the squeeze force is multiplied by this.
    pub force_scale: f64,
}

impl SlipEvent {
    /// Applies the slip now: lowers the jaw's force (returns the force before, to restore with
    /// `ParallelJaw::set_max_force` once the object is released) or breaks the suction seal
    /// (returns None).
    pub fn apply(&self, world: &mut SimWorld, arm: &mut SimArm) -> Result<Option<f64>, SimError> {
        let tool = arm.tool.as_mut().ok_or(SimError::NoTool("tool"))?;
        if let Some(jaw) = tool.parallel_jaw() {
            let before = jaw.spec.max_force;
            jaw.set_max_force(world, before * self.force_scale)?;
            return Ok(Some(before));
        }
        if let Some(cup) = tool.suction() {
            cup.break_seal(world, "injected slip (fault)");
        }
        Ok(None)
    }
}

/// RNG streams, one per fault class (fixed numbers: part of the seeded behaviour).
#[derive(Clone, Copy)]
enum Stream {
    KeypointNoise = 1,
    MissingKeypoints = 2,
    Depth = 3,
    HandEye = 4,
    Encoder = 5,
    Slip = 6,
    Dropout = 7,
    Garbage = 8,
}

fn stream(seed: u64, s: Stream) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(s as u64);
    rng
}

fn random_unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng));
        if let Some(u) = v.try_normalize(1e-9) {
            return u;
        }
    }
}

/// Applies a [`FaultConfig`] with one seed; see the module docs for where each call belongs.
pub struct FaultInjector {
    config: FaultConfig,
    /// `cam_T_believed`: the constant hand-eye error.
    hand_eye: Pose,
    keypoint_rng: ChaCha8Rng,
    missing_rng: ChaCha8Rng,
    depth_rng: ChaCha8Rng,
    encoder_rng: ChaCha8Rng,
    slip_rng: ChaCha8Rng,
    dropout_rng: ChaCha8Rng,
    garbage_rng: ChaCha8Rng,
    stats: FaultStats,
}

impl FaultInjector {
    pub fn new(config: FaultConfig, seed: u64) -> Result<FaultInjector, SimError> {
        config.validate()?;
        let h = &config.hand_eye;
        let mut rng = stream(seed, Stream::HandEye);
        let (dir_t, dir_r) = (random_unit(&mut rng), random_unit(&mut rng));
        let t = Vector3::from(h.translation) + dir_t * h.random_translation;
        let r = UnitQuaternion::from_scaled_axis(Vector3::from(h.rotation))
            * UnitQuaternion::from_scaled_axis(dir_r * h.random_rotation);
        let hand_eye = Pose::from_parts(Translation3::from(t), r);
        let stats = FaultStats {
            hand_eye_translation: t.norm(),
            hand_eye_rotation: r.angle(),
            ..FaultStats::default()
        };
        Ok(FaultInjector {
            keypoint_rng: stream(seed, Stream::KeypointNoise),
            missing_rng: stream(seed, Stream::MissingKeypoints),
            depth_rng: stream(seed, Stream::Depth),
            encoder_rng: stream(seed, Stream::Encoder),
            slip_rng: stream(seed, Stream::Slip),
            dropout_rng: stream(seed, Stream::Dropout),
            garbage_rng: stream(seed, Stream::Garbage),
            config,
            hand_eye,
            stats,
        })
    }

    /// An injector that injects nothing.
    pub fn none() -> FaultInjector {
        FaultInjector::new(FaultConfig::default(), 0).expect("the default config is valid")
    }

    pub fn config(&self) -> &FaultConfig {
        &self.config
    }

    pub fn stats(&self) -> &FaultStats {
        &self.stats
    }

    /// The constant hand-eye error `cam_T_believed` (identity when off).
    pub fn hand_eye_offset(&self) -> Pose {
        self.hand_eye
    }

    /// The cell the controller plans with: `cell` with its camera mount off by the hand-eye
    /// error (in the config and the perception setup alike). The sim camera keeps `cell`'s.
    pub fn believed_cell(&self, cell: &Cell) -> Cell {
        let mut out = cell.clone();
        let mount = match cell.config.camera.mount {
            CameraMount::EyeInHand { flange_T_cam } => CameraMount::EyeInHand {
                flange_T_cam: flange_T_cam * self.hand_eye,
            },
            CameraMount::EyeToHand { base_T_cam } => CameraMount::EyeToHand {
                base_T_cam: base_T_cam * self.hand_eye,
            },
        };
        out.config.camera.mount = mount;
        out.perception.mount = mount;
        out
    }

    /// The controller's reading of the true joint positions `q`.
    pub fn read_encoders(&mut self, q: &[f64]) -> Vec<f64> {
        self.stats.encoder_reads += 1;
        let s = self.config.encoder_noise.std;
        if s == 0.0 {
            return q.to_vec();
        }
        q.iter()
            .map(|v| {
                let e = s * gaussian(&mut self.encoder_rng);
                self.stats.max_encoder_error = self.stats.max_encoder_error.max(e.abs());
                v + e
            })
            .collect()
    }

    /// Effort scale per joint for an arm of `dof` joints.
    pub fn effort_scale(&self, dof: usize) -> Result<Vec<f64>, SimError> {
        let t = &self.config.torque_saturation;
        let bad: Vec<String> = t
            .joints
            .iter()
            .enumerate()
            .filter(|(_, j)| **j >= dof)
            .map(|(i, j)| {
                format!("torque_saturation.joints[{i}]: joint {j}, the arm has {dof} joints")
            })
            .collect();
        super::world::invalid("fault config", bad)?;
        Ok((0..dof)
            .map(|j| {
                if t.joints.is_empty() || t.joints.contains(&j) {
                    t.effort_scale
                } else {
                    1.0
                }
            })
            .collect())
    }

    /// Scales the arm's effort limits (call once, after building it). Nothing to do when the
    /// fault is off.
    pub fn apply_torque_saturation(&mut self, arm: &mut SimArm) -> Result<(), SimError> {
        let scale = self.effort_scale(arm.dof())?;
        if scale.iter().all(|s| *s == 1.0) {
            return Ok(());
        }
        let efforts: Vec<f64> = arm
            .effort_limits()
            .iter()
            .zip(&scale)
            .map(|(e, s)| e * s)
            .collect();
        arm.set_effort_limits(&efforts)?;
        self.stats.effort_scale = Some(self.config.torque_saturation.effort_scale);
        self.stats.saturated_joints = (0..arm.dof()).filter(|j| scale[*j] != 1.0).collect();
        Ok(())
    }

    /// Called when a lift of `lift_duration` s starts: the slip to inject, if any.
    pub fn slip(&mut self, lift_duration: f64) -> Option<SlipEvent> {
        self.stats.lifts += 1;
        let f = &self.config.slip;
        if f.probability == 0.0 {
            return None;
        }
        let (r, at): (f64, f64) = (self.slip_rng.random(), self.slip_rng.random());
        (r < f.probability).then(|| {
            self.stats.slips += 1;
            SlipEvent {
                at: at * lift_duration.max(0.0),
                force_scale: f.force_scale,
            }
        })
    }

    /// Whether this perception call returns nothing (draws from the dropout stream).
    pub fn perception_dropout(&mut self) -> bool {
        let p = self.config.perception_dropout.probability;
        p > 0.0 && self.dropout_rng.random::<f64>() < p
    }

    /// Whether this perception call returns garbage, and which.
    pub fn perception_garbage(&mut self) -> Option<GarbageKind> {
        let g = &self.config.perception_garbage;
        if g.probability == 0.0 || g.kinds.is_empty() {
            return None;
        }
        let (r, pick): (f64, f64) = (self.garbage_rng.random(), self.garbage_rng.random());
        let k = ((pick * g.kinds.len() as f64) as usize).min(g.kinds.len() - 1);
        (r < g.probability).then_some(g.kinds[k])
    }

    /// Corrupts one perception call in place (see the module docs for the order) and counts
    /// what it did.
    pub fn corrupt_perception(
        &mut self,
        input: &mut PerceptionInput,
        depth: Option<&mut DepthImage>,
    ) -> PerceptionFaults {
        self.stats.perception_calls += 1;
        let mut out = PerceptionFaults::default();
        if self.perception_dropout() {
            input.objects.clear();
            out.dropout = true;
            self.stats.dropouts += 1;
            return out;
        }
        if let Some(kind) = self.perception_garbage() {
            self.make_garbage(input, kind);
            out.garbage = Some(kind);
            *self.stats.garbage.entry(kind.name().into()).or_default() += 1;
            return out;
        }
        self.keypoint_noise(input, &mut out);
        self.missing_keypoints(input, &mut out);
        if let Some(d) = depth {
            self.depth_noise(d, &mut out);
        }
        let s = &mut self.stats;
        s.keypoints_noised += out.keypoints_noised;
        s.keypoint_outliers += out.keypoint_outliers;
        s.keypoints_pushed_out += out.keypoints_pushed_out;
        s.keypoints_removed += out.keypoints_removed;
        s.depth_pixels_noised += out.depth_pixels_noised;
        s.depth_holes += out.depth_holes;
        out
    }

    fn keypoint_noise(&mut self, input: &mut PerceptionInput, out: &mut PerceptionFaults) {
        let f = &self.config.keypoint_noise;
        if f.std_px == 0.0 && f.outlier_probability == 0.0 {
            return;
        }
        let cam = input.camera;
        let rng = &mut self.keypoint_rng;
        for d in &mut input.objects {
            for kp in &mut d.keypoints {
                if kp[2] == 0.0 {
                    continue;
                }
                // A fixed number of draws per keypoint keeps the stream aligned.
                let (eu, ev) = (gaussian(rng), gaussian(rng));
                let r: f64 = rng.random();
                let (ou, ov) = (
                    rng.random::<f64>() * 2.0 - 1.0,
                    rng.random::<f64>() * 2.0 - 1.0,
                );
                let (mut u, mut v) = (kp[0] + f.std_px * eu, kp[1] + f.std_px * ev);
                if f.std_px > 0.0 {
                    out.keypoints_noised += 1;
                }
                if r < f.outlier_probability {
                    u += ou * f.outlier_px;
                    v += ov * f.outlier_px;
                    out.keypoint_outliers += 1;
                }
                if cam.contains(u, v) {
                    kp[0] = u;
                    kp[1] = v;
                } else {
                    *kp = [0.0, 0.0, 0.0];
                    out.keypoints_pushed_out += 1;
                }
            }
        }
    }

    fn missing_keypoints(&mut self, input: &mut PerceptionInput, out: &mut PerceptionFaults) {
        let p = self.config.missing_keypoints.probability;
        if p == 0.0 {
            return;
        }
        for d in &mut input.objects {
            for kp in &mut d.keypoints {
                if kp[2] == 0.0 {
                    continue;
                }
                if self.missing_rng.random::<f64>() < p {
                    *kp = [0.0, 0.0, 0.0];
                    out.keypoints_removed += 1;
                }
            }
        }
    }

    fn depth_noise(&mut self, depth: &mut DepthImage, out: &mut PerceptionFaults) {
        let f = &self.config.depth_noise;
        if f.std == 0.0 && f.std_quadratic == 0.0 && f.hole_probability == 0.0 {
            return;
        }
        let rng = &mut self.depth_rng;
        for z in &mut depth.data {
            if !(z.is_finite() && *z > 0.0) {
                continue;
            }
            let zf = *z as f64;
            let r: f64 = rng.random();
            let g = gaussian(rng);
            if r < f.hole_probability {
                *z = f32::NAN;
                out.depth_holes += 1;
                continue;
            }
            let sigma = f.std + f.std_quadratic * zf * zf;
            if sigma > 0.0 {
                let noisy = zf + sigma * g;
                // A reading at or behind the lens is no reading.
                *z = if noisy > 0.0 { noisy as f32 } else { f32::NAN };
                out.depth_pixels_noised += 1;
            }
        }
    }

    fn make_garbage(&mut self, input: &mut PerceptionInput, kind: GarbageKind) {
        let rng = &mut self.garbage_rng;
        let cam = input.camera;
        if input.objects.is_empty() {
            // A detection out of nowhere, at the image centre.
            let (uc, vc) = (0.5 * cam.width as f64, 0.5 * cam.height as f64);
            input.objects.push(Detection {
                id: Some(u32::MAX as u64),
                class: "garbage".into(),
                score: 0.9,
                bbox: BBox {
                    u_min: uc - 10.0,
                    v_min: vc - 10.0,
                    u_max: uc + 10.0,
                    v_max: vc + 10.0,
                },
                mask_area_ratio: 1.0,
                keypoints: vec![],
                keypoints_cam: None,
            });
        }
        let n = input.objects.len();
        // Pin the ids (they default to the index) before anything moves.
        for i in 0..n {
            input.objects[i].id = Some(input.object_id(i));
        }
        let i = ((rng.random::<f64>() * n as f64) as usize).min(n - 1);
        let pick: f64 = rng.random();
        let d = &mut input.objects[i];
        let keypoint = |d: &mut Detection| -> usize {
            if d.keypoints.is_empty() {
                d.keypoints.push([0.0, 0.0, 0.0]);
            }
            ((pick * d.keypoints.len() as f64) as usize).min(d.keypoints.len() - 1)
        };
        match kind {
            GarbageKind::NanKeypoint => {
                let k = keypoint(d);
                d.keypoints[k] = [f64::NAN, f64::NAN, 2.0];
            }
            GarbageKind::OutOfImageKeypoint => {
                let k = keypoint(d);
                d.keypoints[k] = [cam.width as f64 + 50.0 + 500.0 * pick, -40.0, 2.0];
            }
            GarbageKind::AbsurdScore => {
                let scores = [-1.0, 42.0, f64::NAN, f64::INFINITY];
                d.score = scores[((pick * 4.0) as usize).min(3)];
            }
            GarbageKind::WrongKeypointCount => {
                if pick < 0.5 && !d.keypoints.is_empty() {
                    d.keypoints.pop();
                } else {
                    d.keypoints
                        .push([0.5 * cam.width as f64, 0.5 * cam.height as f64, 2.0]);
                }
            }
            GarbageKind::NanBbox => d.bbox.u_max = f64::NAN,
            GarbageKind::BadVisibility => {
                let k = keypoint(d);
                d.keypoints[k][2] = if pick < 0.5 { 3.0 } else { 0.5 };
            }
            GarbageKind::DuplicateId => {
                let copy = d.clone();
                input.objects.push(copy);
            }
        }
    }
}
