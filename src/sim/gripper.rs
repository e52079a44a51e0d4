//! The tool on the flange, and the grasp check.
//!
//! Geometry follows `collision::shapes` (TCP frame, approach +z): a parallel-jaw gripper has two
//! finger boxes closing along x, the palm right behind them; a suction cup has its lip at the TCP
//! (z = 0), the cup behind it along −z, then the stem.
//!
//! - Parallel jaw: each finger is a dynamic body on a prismatic joint along x with a force-
//!   limited motor: an impulse joint to the flange body, or on the multibody arm, with
//!   [`ParallelJawSpec::fingers_in_multibody`], a multibody joint in the arm's reduced-coordinate
//!   tree. Either way the force is limited the same way: closing is a velocity motor
//!   (target speed `speed`, damping `force/speed × 10`) whose force is capped at `max_force`;
//!   once the pads are blocked by an object the motor saturates, and each finger squeezes with
//!   exactly `max_force`. The two fingers are coupled as by a gear (each one's speed target leans
//!   towards the other's travel, updated every physics step), so a held object stays centred.
//! - Suction: [`SuctionCup::activate`] casts rays along the cup axis from the lip ring and its
//!   centre; it seals when every ray meets the same object, with a surface normal within
//!   `max_tilt` of the axis, no farther than `max_gap` from the lip and no deeper than the
//!   bellows' `compliance` into it (one face covers the whole lip, square enough to the cup). A seal creates a fixed joint (at the current relative pose) between the
//!   flange body and the object; it breaks when the joint force exceeds `max_force` or the
//!   peeling moment `max_force × lip radius`.
//! - Grasp check ([`GraspMonitor`], [`lift_and_hold`]): the object must rise with the tool and
//!   stay put relative to the TCP (within `max_slip`) through the lift and the hold time (10 s in
//!   seed 001).

use super::arm::{ArmKind, SimArm};
use super::world::{invalid, Owner, SimWorld};
use super::{from_rapier, groups, to_rapier, vec_from_rapier, vec_to_rapier, SimError};
use crate::spatial::Pose;
use nalgebra::Vector3;
use rapier3d::math::{Pose as RPose, Rotation as RRotation, Vector as RVector};
use rapier3d::prelude::{
    ColliderBuilder, FixedJointBuilder, GenericJoint, GenericJointBuilder, ImpulseJointHandle,
    JointAxesMask, JointAxis, MotorModel, MultibodyJointHandle, QueryFilter, Ray, RigidBodyBuilder,
    RigidBodyHandle,
};

/// Gain of the finger coupling (1/s): a 1 mm asymmetry changes each finger's speed target by
/// 20 mm/s.
const CENTRING_GAIN: f64 = 20.0;

/// A parallel-jaw gripper (fields as `collision::ParallelGripper`, plus its dynamics).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ParallelJawSpec {
    /// Largest distance between the finger pads (m).
    pub max_opening: f64,
    /// Each finger: [thickness along x, width along y, length along z] (m).
    pub finger_size: [f64; 3],
    /// Palm box [x, y, z] (m), centred on the approach axis, right behind the fingers.
    pub palm_size: [f64; 3],
    /// z of the fingertips in the TCP frame (m).
    pub fingertip_z: f64,
    /// Squeeze force of each finger once blocked (N).
    pub max_force: f64,
    /// Finger speed while closing or opening (m/s).
    pub speed: f64,
    pub finger_mass: f64,
    /// Friction of the finger pads (rubber).
    pub pad_friction: f64,
    /// On a multibody arm, put the finger joints in the arm's multibody (false: impulse joints
    /// to the flange link, as on the kinematic arm). Off, the Panda cell's episodes run ~20 %
    /// faster: rapier rebuilds the multibody's mass matrix every substep, at a cost growing with
    /// the square of its degrees of freedom (9 with the fingers, 7 without).
    pub fingers_in_multibody: bool,
}

impl ParallelJawSpec {
    /// A gripper with the given opening and finger size, a palm just wide enough, the fingertips
    /// at the TCP, 20 N per finger, 0.05 m/s, 100 g fingers (each with its share of the drive)
    /// with rubber pads (friction 1.0), on impulse joints. With 30 g impulse-jointed fingers
    /// the solver let a 0.55 kg cover's 16 mm pin squeeze out between 70 N pads (seed 001: 3 of
    /// 63 attempts; 0 of 60 with 100 g): a lighter finger against a heavier object converges
    /// worse.
    pub fn new(max_opening: f64, finger_size: [f64; 3]) -> ParallelJawSpec {
        ParallelJawSpec {
            max_opening,
            finger_size,
            palm_size: [
                max_opening + 2.0 * finger_size[0] + 0.01,
                finger_size[1] + 0.01,
                0.02,
            ],
            fingertip_z: 0.0,
            max_force: 20.0,
            speed: 0.05,
            finger_mass: 0.1,
            pad_friction: 1.0,
            fingers_in_multibody: false,
        }
    }

    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        let mut pos = |name: &str, v: f64| {
            if !(v.is_finite() && v > 0.0) {
                p.push(format!(
                    "parallel_jaw.{name} must be finite and > 0, got {v}"
                ));
            }
        };
        pos("max_opening", self.max_opening);
        for k in 0..3 {
            pos(&format!("finger_size[{k}]"), self.finger_size[k]);
            pos(&format!("palm_size[{k}]"), self.palm_size[k]);
        }
        pos("max_force", self.max_force);
        pos("speed", self.speed);
        pos("finger_mass", self.finger_mass);
        if !self.fingertip_z.is_finite() {
            p.push(format!(
                "parallel_jaw.fingertip_z must be finite, got {}",
                self.fingertip_z
            ));
        }
        if !(self.pad_friction.is_finite() && self.pad_friction >= 0.0) {
            p.push(format!(
                "parallel_jaw.pad_friction must be >= 0, got {}",
                self.pad_friction
            ));
        }
        p
    }
}

/// A suction cup (fields as `collision::SuctionCup`, plus its seal and holding force).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SuctionSpec {
    pub cup_diameter: f64,
    pub cup_length: f64,
    pub stem_diameter: f64,
    pub stem_length: f64,
    /// Largest lip-to-surface distance that still seals (m).
    pub max_gap: f64,
    /// Largest angle between the surface normal and the cup axis that still seals (rad).
    pub max_tilt: f64,
    /// Bellows stroke (m): how far the lip may be pressed into the surface (the cup compresses).
    pub compliance: f64,
    /// Holding force (N): vacuum × lip area.
    pub max_force: f64,
    /// Rays on the lip ring (plus one on the axis).
    pub lip_rays: usize,
}

impl SuctionSpec {
    /// A bellows cup of this diameter, 20 mm long on a 40 mm stem, 5 mm stroke; seals when the
    /// whole lip is within 3 mm of one face tilted at most 15°; holds 60 kPa × lip area (42 N for
    /// a 30 mm cup).
    pub fn new(cup_diameter: f64) -> SuctionSpec {
        let r = 0.5 * cup_diameter;
        SuctionSpec {
            cup_diameter,
            cup_length: 0.02,
            stem_diameter: 0.5 * cup_diameter,
            stem_length: 0.04,
            max_gap: 0.003,
            max_tilt: 15f64.to_radians(),
            compliance: 0.005,
            max_force: 60e3 * std::f64::consts::PI * r * r,
            lip_rays: 8,
        }
    }

    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        for (name, v) in [
            ("cup_diameter", self.cup_diameter),
            ("cup_length", self.cup_length),
            ("stem_diameter", self.stem_diameter),
            ("stem_length", self.stem_length),
            ("max_gap", self.max_gap),
            ("compliance", self.compliance),
            ("max_force", self.max_force),
        ] {
            if !(v.is_finite() && v > 0.0) {
                p.push(format!("suction.{name} must be finite and > 0, got {v}"));
            }
        }
        if !(self.max_tilt.is_finite() && self.max_tilt > 0.0 && self.max_tilt < 1.5) {
            p.push(format!(
                "suction.max_tilt must be in (0, 1.5) rad, got {}",
                self.max_tilt
            ));
        }
        if self.lip_rays < 3 {
            p.push(format!(
                "suction.lip_rays must be >= 3, got {}",
                self.lip_rays
            ));
        }
        p
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ToolSpec {
    ParallelJaw(ParallelJawSpec),
    Suction(SuctionSpec),
}

enum FingerJoints {
    Multibody([MultibodyJointHandle; 2]),
    Impulse([ImpulseJointHandle; 2]),
}

/// The gripper as built in the world.
pub struct ParallelJaw {
    pub spec: ParallelJawSpec,
    /// Left (−x) and right (+x) fingers.
    pub fingers: [RigidBodyHandle; 2],
    joints: FingerJoints,
    flange_body: RigidBodyHandle,
    body_T_tcp: Pose,
    closing: bool,
}

/// The suction cup as built in the world.
pub struct SuctionCup {
    pub spec: SuctionSpec,
    flange_body: RigidBodyHandle,
    body_T_tcp: Pose,
    held: Option<(usize, ImpulseJointHandle)>,
    /// The held object's sleep settings, restored on release.
    saved_activation: Option<rapier3d::prelude::RigidBodyActivation>,
    /// Why the last held object was let go without a `release` (force, removed object).
    pub detached: Option<String>,
    /// Largest joint force seen while holding (N).
    pub peak_force: f64,
}

pub enum SimTool {
    ParallelJaw(ParallelJaw),
    Suction(SuctionCup),
}

fn body_pose(world: &SimWorld, b: RigidBodyHandle) -> Pose {
    from_rapier(world.physics.bodies[b].position())
}

impl SimTool {
    pub(crate) fn attach(
        world: &mut SimWorld,
        arm: &SimArm,
        spec: &ToolSpec,
        flange_T_tcp: &Pose,
    ) -> Result<SimTool, SimError> {
        let (flange_body, body_T_flange) = arm.flange_body();
        let body_T_tcp = body_T_flange * flange_T_tcp;
        let gravity_scale = if arm.gravity_compensation() { 0.0 } else { 1.0 };
        match spec {
            ToolSpec::ParallelJaw(g) => {
                invalid("parallel-jaw gripper", g.problems())?;
                let [tx, wy, lz] = g.finger_size;
                let zf = g.fingertip_z - 0.5 * lz;
                let zp = g.fingertip_z - lz - 0.5 * g.palm_size[2];
                let palm = ColliderBuilder::cuboid(
                    0.5 * g.palm_size[0] as f32,
                    0.5 * g.palm_size[1] as f32,
                    0.5 * g.palm_size[2] as f32,
                )
                .position(to_rapier(&(body_T_tcp * Pose::translation(0.0, 0.0, zp))))
                .density(0.0)
                .friction(0.5)
                .collision_groups(groups::robot())
                .user_data(Owner::Tool(0).encode());
                world.physics.colliders.insert_with_parent(
                    palm,
                    flange_body,
                    &mut world.physics.bodies,
                );
                let world_T_tcp = body_pose(world, flange_body) * body_T_tcp;
                let volume = tx * wy * lz;
                let half_open = 0.5 * g.max_opening;
                let mut fingers = [RigidBodyHandle::invalid(); 2];
                let mut joint_data: Vec<GenericJoint> = Vec::new();
                for (k, side) in [-1.0f64, 1.0].into_iter().enumerate() {
                    // Finger centre when fully open; the joint axis points inward (closing).
                    let x0 = side * (half_open + 0.5 * tx);
                    let tcp_T_finger = Pose::translation(x0, 0.0, zf);
                    let body = RigidBodyBuilder::dynamic()
                        .pose(to_rapier(&(world_T_tcp * tcp_T_finger)))
                        .can_sleep(false)
                        .gravity_scale(gravity_scale)
                        .build();
                    let body = world.physics.bodies.insert(body);
                    let c =
                        ColliderBuilder::cuboid(0.5 * tx as f32, 0.5 * wy as f32, 0.5 * lz as f32)
                            .density((g.finger_mass / volume) as f32)
                            .friction(g.pad_friction as f32)
                            .collision_groups(groups::robot())
                            .user_data(Owner::Tool(1 + k).encode());
                    world
                        .physics
                        .colliders
                        .insert_with_parent(c, body, &mut world.physics.bodies);
                    fingers[k] = body;
                    // Left finger closes along +x, right along −x (a half turn about z).
                    let turn = if side < 0.0 {
                        RPose::IDENTITY
                    } else {
                        RPose::from_rotation(RRotation::from_rotation_z(std::f32::consts::PI))
                    };
                    let frame1 = to_rapier(&(body_T_tcp * tcp_T_finger)) * turn;
                    let joint = GenericJointBuilder::new(JointAxesMask::LOCKED_PRISMATIC_AXES)
                        .local_frame1(frame1)
                        .local_frame2(turn)
                        .limits(JointAxis::LinX, [0.0, half_open as f32])
                        .contacts_enabled(false)
                        .build();
                    joint_data.push(joint);
                }
                let joints = match arm.kind() {
                    ArmKind::Multibody if g.fingers_in_multibody => {
                        let mut h = Vec::new();
                        for k in 0..2 {
                            h.push(
                                world
                                    .physics
                                    .multibody_joints
                                    .insert(flange_body, fingers[k], joint_data[k], true)
                                    .ok_or_else(|| SimError::Robot {
                                        robot: arm.model.name.clone(),
                                        problem: "the finger joint could not join the multibody"
                                            .into(),
                                    })?,
                            );
                        }
                        FingerJoints::Multibody([h[0], h[1]])
                    }
                    _ => {
                        let h0 = world.physics.impulse_joints.insert(
                            flange_body,
                            fingers[0],
                            joint_data[0],
                            true,
                        );
                        let h1 = world.physics.impulse_joints.insert(
                            flange_body,
                            fingers[1],
                            joint_data[1],
                            true,
                        );
                        FingerJoints::Impulse([h0, h1])
                    }
                };
                let mut jaw = ParallelJaw {
                    spec: g.clone(),
                    fingers,
                    joints,
                    flange_body,
                    body_T_tcp,
                    closing: false,
                };
                jaw.apply_motor(world);
                Ok(SimTool::ParallelJaw(jaw))
            }
            ToolSpec::Suction(s) => {
                invalid("suction cup", s.problems())?;
                // The last `compliance` of the cup is the bellows, which folds when pressed on
                // a face: the rigid collider stops that far behind the lip.
                let rigid = (s.cup_length - s.compliance).max(0.2 * s.cup_length);
                let cup =
                    ColliderBuilder::cylinder(0.5 * rigid as f32, 0.5 * s.cup_diameter as f32)
                        .position(
                            to_rapier(
                                &(body_T_tcp
                                    * Pose::translation(0.0, 0.0, -s.cup_length + 0.5 * rigid)),
                            ) * RPose::rotation(RVector::X * std::f32::consts::FRAC_PI_2),
                        )
                        .density(0.0)
                        .friction(1.0)
                        .collision_groups(groups::robot())
                        .user_data(Owner::Tool(0).encode());
                let stem = ColliderBuilder::cylinder(
                    0.5 * s.stem_length as f32,
                    0.5 * s.stem_diameter as f32,
                )
                .position(
                    to_rapier(
                        &(body_T_tcp
                            * Pose::translation(0.0, 0.0, -s.cup_length - 0.5 * s.stem_length)),
                    ) * RPose::rotation(RVector::X * std::f32::consts::FRAC_PI_2),
                )
                .density(0.0)
                .collision_groups(groups::robot())
                .user_data(Owner::Tool(1).encode());
                for c in [cup, stem] {
                    world.physics.colliders.insert_with_parent(
                        c,
                        flange_body,
                        &mut world.physics.bodies,
                    );
                }
                Ok(SimTool::Suction(SuctionCup {
                    spec: s.clone(),
                    flange_body,
                    body_T_tcp,
                    held: None,
                    saved_activation: None,
                    detached: None,
                    peak_force: 0.0,
                }))
            }
        }
    }

    pub(crate) fn after_step(&mut self, world: &mut SimWorld) {
        match self {
            SimTool::Suction(s) => s.after_step(world),
            SimTool::ParallelJaw(g) => g.apply_motor(world),
        }
    }

    /// After the arm was teleported: fingers back on their joints.
    pub(crate) fn after_teleport(&mut self, world: &mut SimWorld) {
        if let SimTool::ParallelJaw(g) = self {
            g.snap_fingers(world);
        }
    }

    pub fn parallel_jaw(&mut self) -> Option<&mut ParallelJaw> {
        match self {
            SimTool::ParallelJaw(g) => Some(g),
            _ => None,
        }
    }

    pub fn suction(&mut self) -> Option<&mut SuctionCup> {
        match self {
            SimTool::Suction(s) => Some(s),
            _ => None,
        }
    }

    /// The object the tool holds, by contact (jaw: touching both fingers) or by seal.
    pub fn held_object(&self, world: &SimWorld) -> Option<usize> {
        match self {
            SimTool::ParallelJaw(g) => g.object_between_fingers(world),
            SimTool::Suction(s) => s.held_object(),
        }
    }
}

impl ParallelJaw {
    fn apply_motor(&mut self, world: &mut SimWorld) {
        let base = if self.closing {
            self.spec.speed
        } else {
            -self.spec.speed
        };
        // The fingers of a real parallel gripper are geared to one drive: they move together.
        // Two independent force-limited fingers would let the squeezed object drift sideways
        // with them (neutral equilibrium). So each finger's speed target leans towards the
        // other's travel, which keeps the pair centred on the TCP.
        let c = self.finger_travel(world);
        let v = [
            base + CENTRING_GAIN * (c[1] - c[0]),
            base + CENTRING_GAIN * (c[0] - c[1]),
        ];
        // Damping so that the velocity motor reaches its force cap at a tenth of its speed
        // error: stiff speed control, force limited by max_force.
        let damping = (10.0 * self.spec.max_force / self.spec.speed) as f32;
        let f = self.spec.max_force as f32;
        let set = |data: &mut GenericJoint, v: f64| {
            data.set_motor(JointAxis::LinX, 0.0, v as f32, 0.0, damping)
                .set_motor_model(JointAxis::LinX, MotorModel::ForceBased)
                .set_motor_max_force(JointAxis::LinX, f);
        };
        match &self.joints {
            FingerJoints::Multibody(h) => {
                for (k, hk) in h.iter().enumerate() {
                    if let Some((mb, id)) = world.physics.multibody_joints.get_mut(*hk) {
                        if let Some(link) = mb.link_mut(id) {
                            set(&mut link.joint.data, v[k]);
                        }
                    }
                }
            }
            FingerJoints::Impulse(h) => {
                for (k, hk) in h.iter().enumerate() {
                    if let Some(j) = world.physics.impulse_joints.get_mut(*hk, false) {
                        set(&mut j.data, v[k]);
                    }
                }
            }
        }
    }

    /// Closing travel of each finger from fully open (m), from the finger bodies.
    pub fn finger_travel(&self, world: &SimWorld) -> [f64; 2] {
        let tcp_inv = self.world_T_tcp(world).inverse();
        let tx = self.spec.finger_size[0];
        let half = 0.5 * self.spec.max_opening;
        let x = |k: usize| {
            (tcp_inv * body_pose(world, self.fingers[k]))
                .translation
                .vector
                .x
        };
        // Left pad at x_left + t/2 starts at −half; right pad at x_right − t/2 starts at +half.
        [x(0) + 0.5 * tx + half, half - (x(1) - 0.5 * tx)]
    }

    /// Closes with the force limit (the fingers stop on the object and squeeze).
    pub fn close(&mut self, world: &mut SimWorld) {
        self.closing = true;
        self.apply_motor(world);
    }

    pub fn open(&mut self, world: &mut SimWorld) {
        self.closing = false;
        self.apply_motor(world);
    }

    pub fn is_closing(&self) -> bool {
        self.closing
    }

    /// Changes the squeeze force (N), e.g. to inject object slip.
    pub fn set_max_force(&mut self, world: &mut SimWorld, force: f64) -> Result<(), SimError> {
        if !(force.is_finite() && force > 0.0) {
            return Err(SimError::Invalid {
                what: "gripper force".into(),
                problems: vec![format!("max_force must be > 0, got {force}")],
            });
        }
        self.spec.max_force = force;
        self.apply_motor(world);
        Ok(())
    }

    fn world_T_tcp(&self, world: &SimWorld) -> Pose {
        body_pose(world, self.flange_body) * self.body_T_tcp
    }

    /// Distance between the finger pads (m), from the finger bodies.
    pub fn opening(&self, world: &SimWorld) -> f64 {
        let tcp = self.world_T_tcp(world);
        let tx = self.spec.finger_size[0];
        let x: Vec<f64> = self
            .fingers
            .iter()
            .map(|f| (tcp.inverse() * body_pose(world, *f)).translation.vector.x)
            .collect();
        (x[1] - 0.5 * tx) - (x[0] + 0.5 * tx)
    }

    fn snap_fingers(&mut self, world: &mut SimWorld) {
        let tcp = self.world_T_tcp(world);
        let half = 0.5 * self.opening(world).clamp(0.0, self.spec.max_opening);
        let tx = self.spec.finger_size[0];
        let zf = self.spec.fingertip_z - 0.5 * self.spec.finger_size[2];
        for (k, side) in [-1.0f64, 1.0].into_iter().enumerate() {
            let p = tcp * Pose::translation(side * (half + 0.5 * tx), 0.0, zf);
            if let Some(b) = world.physics.bodies.get_mut(self.fingers[k]) {
                b.set_position(to_rapier(&p), true);
                b.set_linvel(RVector::ZERO, true);
                b.set_angvel(RVector::ZERO, true);
            }
        }
    }

    /// Objects touching each finger (active contacts).
    pub fn finger_contacts(&self, world: &SimWorld) -> [Vec<usize>; 2] {
        let mut out = [Vec::new(), Vec::new()];
        for (k, f) in self.fingers.iter().enumerate() {
            for &c in world.physics.bodies[*f].colliders() {
                for pair in world.physics.narrow_phase.contact_pairs_with(c) {
                    if !pair.has_any_active_contact() {
                        continue;
                    }
                    let other = if pair.collider1 == c {
                        pair.collider2
                    } else {
                        pair.collider1
                    };
                    if let Owner::Object(i) = world.owner(other) {
                        if !out[k].contains(&i) {
                            out[k].push(i);
                        }
                    }
                }
            }
        }
        out
    }

    /// The object between the fingers: of those touching both, the one nearest the TCP. A
    /// neighbour can touch both fingers too (under the fingertips, against a finger's back)
    /// while the fingers close on the target.
    pub fn object_between_fingers(&self, world: &SimWorld) -> Option<usize> {
        let [l, r] = self.finger_contacts(world);
        let tcp = self.world_T_tcp(world).translation.vector;
        l.into_iter()
            .filter(|i| r.contains(i))
            .map(|i| (world.object_distance_to_point(i, &tcp), i))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, i)| i)
    }
}

/// Result of a seal test.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SealCheck {
    pub sealed: bool,
    pub object: Option<usize>,
    /// Largest lip-to-surface distance over the rays (m; negative = pressed in).
    pub max_gap: f64,
    /// Largest angle between a surface normal and the cup axis (rad).
    pub max_tilt: f64,
    pub reason: Option<String>,
}

impl SuctionCup {
    fn world_T_tcp(&self, world: &SimWorld) -> Pose {
        body_pose(world, self.flange_body) * self.body_T_tcp
    }

    pub fn held_object(&self) -> Option<usize> {
        self.held.map(|(i, _)| i)
    }

    /// Whether the cup would seal now (no side effects).
    pub fn seal_check(&self, world: &SimWorld) -> SealCheck {
        let tcp = self.world_T_tcp(world);
        let s = &self.spec;
        let axis = tcp.rotation * Vector3::z();
        let r = 0.45 * s.cup_diameter; // just inside the lip
        let back = 0.5 * s.cup_length; // rays start inside the cup, which they ignore
        let mut starts = vec![Vector3::zeros()];
        for k in 0..s.lip_rays {
            let a = 2.0 * std::f64::consts::PI * k as f64 / s.lip_rays as f64;
            starts.push(Vector3::new(r * a.cos(), r * a.sin(), 0.0));
        }
        let not_robot =
            |_h, c: &rapier3d::prelude::Collider| !Owner::decode(c.user_data).is_robot();
        let filter = QueryFilter::default().predicate(&not_robot);
        let qp = world.physics.query_pipeline_with_filter(filter);
        let mut check = SealCheck {
            sealed: false,
            object: None,
            max_gap: f64::NEG_INFINITY,
            max_tilt: 0.0,
            reason: None,
        };
        // Look a cup diameter past the lip, so that a tilted face is seen (and reported as
        // tilted) rather than missed.
        let reach = back + s.max_gap + s.cup_diameter;
        let mut min_gap = f64::INFINITY;
        let mut worst_ray = 0;
        for (k, p) in starts.iter().enumerate() {
            let origin = tcp * nalgebra::Point3::from(p - Vector3::z() * back);
            let ray = Ray::new(vec_to_rapier(&origin.coords), vec_to_rapier(&axis));
            let Some((h, hit)) = qp.cast_ray_and_get_normal(&ray, reach as f32, true) else {
                check.reason = Some(format!(
                    "lip ray {k}: no surface within {:.1} mm of the lip",
                    (reach - back) * 1e3
                ));
                return check;
            };
            let Owner::Object(i) = world.owner(h) else {
                check.reason = Some(format!(
                    "lip ray {k}: meets {:?}, not an object",
                    world.owner(h)
                ));
                return check;
            };
            match check.object {
                None => check.object = Some(i),
                Some(o) if o != i => {
                    check.reason = Some(format!("the lip spans objects {o} and {i}"));
                    return check;
                }
                _ => {}
            }
            let gap = hit.time_of_impact as f64 - back;
            if gap > check.max_gap {
                check.max_gap = gap;
                worst_ray = k;
            }
            min_gap = min_gap.min(gap);
            let n = vec_from_rapier(hit.normal);
            let tilt = (-n.dot(&axis)).clamp(-1.0, 1.0).acos();
            check.max_tilt = check.max_tilt.max(tilt);
        }
        // The most telling reason first: a tilted face, then a gap, then a lip pressed in
        // beyond the bellows' stroke.
        check.reason = if check.max_tilt > s.max_tilt {
            Some(format!(
                "surface tilted {:.1}° from the cup axis (limit {:.1}°)",
                check.max_tilt.to_degrees(),
                s.max_tilt.to_degrees()
            ))
        } else if check.max_gap > s.max_gap {
            Some(format!(
                "lip ray {worst_ray}: {:.1} mm from the surface (limit {:.1} mm)",
                check.max_gap * 1e3,
                s.max_gap * 1e3
            ))
        } else if min_gap < -s.compliance {
            Some(format!(
                "the lip is pressed {:.1} mm in, beyond the bellows' {:.1} mm stroke",
                -min_gap * 1e3,
                s.compliance * 1e3
            ))
        } else {
            None
        };
        check.sealed = check.reason.is_none();
        check
    }

    /// Switches the vacuum on: attaches the object when the cup seals. Returns the seal test.
    pub fn activate(&mut self, world: &mut SimWorld) -> SealCheck {
        let check = self.seal_check(world);
        if self.held.is_some() || !check.sealed {
            return check;
        }
        let Some(i) = check.object else { return check };
        let obj_body = world.objects[i].body;
        let world_T_body = body_pose(world, self.flange_body);
        let world_T_obj = body_pose(world, obj_body);
        let joint = FixedJointBuilder::new()
            .local_frame1(to_rapier(&(world_T_body.inverse() * world_T_obj)))
            .local_frame2(RPose::IDENTITY)
            .contacts_enabled(false)
            .build();
        let h = world
            .physics
            .impulse_joints
            .insert(self.flange_body, obj_body, joint, true);
        // A kinematic flange is in no island: alone in its own, the held object would fall
        // asleep while the arm lifts it and then stay put, the joint pulling at it in vain.
        let rb = &mut world.physics.bodies[obj_body];
        self.saved_activation = Some(*rb.activation());
        *rb.activation_mut() = rapier3d::prelude::RigidBodyActivation::cannot_sleep();
        rb.wake_up(true);
        self.held = Some((i, h));
        self.detached = None;
        self.peak_force = 0.0;
        check
    }

    /// Switches the vacuum off.
    pub fn release(&mut self, world: &mut SimWorld) {
        if let Some((i, h)) = self.held.take() {
            world.physics.impulse_joints.remove(h, true);
            let saved = self.saved_activation.take();
            if let Some(rb) = world
                .objects
                .get(i)
                .filter(|o| o.active)
                .and_then(|o| world.physics.bodies.get_mut(o.body))
            {
                if let Some(a) = saved {
                    *rb.activation_mut() = a;
                }
                rb.wake_up(true);
            }
        }
    }

    /// Lets go as if the seal broke (fault injection: slip).
    pub fn break_seal(&mut self, world: &mut SimWorld, reason: &str) {
        if self.held.is_some() {
            self.release(world);
            self.detached = Some(reason.to_string());
        }
    }

    fn after_step(&mut self, world: &mut SimWorld) {
        let Some((i, h)) = self.held else { return };
        if !world.objects.get(i).is_some_and(|o| o.active) {
            self.held = None;
            self.detached = Some(format!("object {i} left the world"));
            return;
        }
        let Some(j) = world.physics.impulse_joints.get(h) else {
            self.held = None;
            self.detached = Some("the seal joint vanished".into());
            return;
        };
        let dt = world.physics_dt();
        let imp = j.impulses;
        let force = Vector3::new(imp[0] as f64, imp[1] as f64, imp[2] as f64).norm() / dt;
        let torque = Vector3::new(imp[3] as f64, imp[4] as f64, imp[5] as f64).norm() / dt;
        self.peak_force = self.peak_force.max(force);
        let r = 0.5 * self.spec.cup_diameter;
        if force > self.spec.max_force || torque > self.spec.max_force * r {
            self.release(world);
            self.detached = Some(format!(
                "seal broke: pull {force:.1} N, peel {torque:.2} N·m (limits {:.1} N, {:.2} N·m)",
                self.spec.max_force,
                self.spec.max_force * r
            ));
        }
    }
}

/// Limits of the grasp check.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GraspSettings {
    /// Largest drift of the object relative to the TCP (m).
    pub max_slip: f64,
    /// Largest rotation of the object relative to the TCP (rad).
    pub max_slip_angle: f64,
    /// The object must rise at least this fraction of the TCP's rise.
    pub min_lift_fraction: f64,
    /// How long the object must stay held after the lift (s); 10 s in seed 001.
    pub hold_time: f64,
}

impl Default for GraspSettings {
    fn default() -> Self {
        GraspSettings {
            max_slip: 0.01,
            max_slip_angle: 0.2,
            min_lift_fraction: 0.8,
            hold_time: 10.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum GraspOutcome {
    Held,
    Dropped { reason: String, at_time: f64 },
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GraspReport {
    pub object: usize,
    pub outcome: GraspOutcome,
    /// Rise of the TCP and of the object since the monitor started (m).
    pub tcp_rise: f64,
    pub object_rise: f64,
    /// Largest drift and rotation of the object relative to the TCP (m, rad).
    pub max_slip: f64,
    pub max_slip_angle: f64,
    /// Simulated time monitored (s).
    pub duration: f64,
}

impl GraspReport {
    pub fn held(&self) -> bool {
        self.outcome == GraspOutcome::Held
    }
}

/// Watches one grasped object while the arm moves: call [`GraspMonitor::update`] after every
/// `step`, [`GraspMonitor::finish`] at the end.
pub struct GraspMonitor {
    pub settings: GraspSettings,
    pub object: usize,
    tcp_T_object: Pose,
    /// The object's symmetry axis (object frame): a turn about it changes nothing, so it is
    /// not counted as a turn in the fingers.
    symmetry_axis: Option<Vector3<f64>>,
    tcp_z0: f64,
    obj_z0: f64,
    t0: f64,
    max_slip: f64,
    max_slip_angle: f64,
    tcp_rise: f64,
    object_rise: f64,
    dropped: Option<(String, f64)>,
}

impl GraspMonitor {
    pub fn start(
        world: &SimWorld,
        arm: &SimArm,
        object: usize,
        settings: GraspSettings,
    ) -> Result<GraspMonitor, SimError> {
        let obj = world.object_pose(object)?;
        let tcp = arm.tcp_pose(world);
        let symmetry_axis = world
            .objects
            .get(object)
            .and_then(|o| world.specs.get(o.spec))
            .and_then(|s| s.symmetry_axis)
            .and_then(|a| a.try_normalize(1e-12));
        Ok(GraspMonitor {
            settings,
            object,
            tcp_T_object: tcp.inverse() * obj,
            symmetry_axis,
            tcp_z0: tcp.translation.z,
            obj_z0: obj.translation.z,
            t0: world.time(),
            max_slip: 0.0,
            max_slip_angle: 0.0,
            tcp_rise: 0.0,
            object_rise: 0.0,
            dropped: None,
        })
    }

    /// Checks the grasp now; returns false once the object is lost (the reason is kept).
    pub fn update(&mut self, world: &SimWorld, arm: &SimArm) -> bool {
        if self.dropped.is_some() {
            return false;
        }
        let now = world.time();
        let obj = match world.object_pose(self.object) {
            Ok(p) => p,
            Err(_) => {
                self.dropped = Some(("the object left the world".into(), now));
                return false;
            }
        };
        let tcp = arm.tcp_pose(world);
        let rel = tcp.inverse() * obj;
        let drift = (rel.translation.vector - self.tcp_T_object.translation.vector).norm();
        let turn = self.tcp_T_object.rotation.inverse() * rel.rotation;
        let angle = match self.symmetry_axis {
            Some(a) => swing_angle(&turn, &a),
            None => turn.angle(),
        };
        self.max_slip = self.max_slip.max(drift);
        self.max_slip_angle = self.max_slip_angle.max(angle);
        self.tcp_rise = tcp.translation.z - self.tcp_z0;
        self.object_rise = obj.translation.z - self.obj_z0;
        if let Some(SimTool::Suction(s)) = &arm.tool {
            if s.held_object() != Some(self.object) {
                let why = s
                    .detached
                    .clone()
                    .unwrap_or_else(|| "the vacuum is off".into());
                self.dropped = Some((format!("suction lost the object: {why}"), now));
                return false;
            }
        }
        if drift > self.settings.max_slip {
            self.dropped = Some((
                format!(
                    "the object slipped {:.1} mm relative to the TCP (limit {:.1} mm)",
                    drift * 1e3,
                    self.settings.max_slip * 1e3
                ),
                now,
            ));
            return false;
        }
        if angle > self.settings.max_slip_angle {
            self.dropped = Some((
                format!(
                    "the object turned {:.1}° relative to the TCP (limit {:.1}°)",
                    angle.to_degrees(),
                    self.settings.max_slip_angle.to_degrees()
                ),
                now,
            ));
            return false;
        }
        true
    }

    pub fn finish(&self, world: &SimWorld) -> GraspReport {
        let mut outcome = match &self.dropped {
            Some((reason, t)) => GraspOutcome::Dropped {
                reason: reason.clone(),
                at_time: *t,
            },
            None => GraspOutcome::Held,
        };
        if outcome == GraspOutcome::Held
            && self.tcp_rise > 0.0
            && self.object_rise < self.settings.min_lift_fraction * self.tcp_rise
        {
            outcome = GraspOutcome::Dropped {
                reason: format!(
                    "the object was not lifted: it rose {:.1} mm of the TCP's {:.1} mm",
                    self.object_rise * 1e3,
                    self.tcp_rise * 1e3
                ),
                at_time: world.time(),
            };
        }
        GraspReport {
            object: self.object,
            outcome,
            tcp_rise: self.tcp_rise,
            object_rise: self.object_rise,
            max_slip: self.max_slip,
            max_slip_angle: self.max_slip_angle,
            duration: world.time() - self.t0,
        }
    }
}

/// Angle of `q` once its twist about the unit `axis` is taken out (swing–twist split).
fn swing_angle(q: &nalgebra::UnitQuaternion<f64>, axis: &Vector3<f64>) -> f64 {
    let v = q.imag();
    let along = axis * v.dot(axis);
    let twist = nalgebra::Quaternion::new(q.w, along.x, along.y, along.z);
    if twist.norm() < 1e-12 {
        // A half turn about an axis across the symmetry axis: all swing.
        return q.angle();
    }
    let twist = nalgebra::UnitQuaternion::from_quaternion(twist);
    (q * twist.inverse()).angle()
}

/// Lifts a grasped object along `reference(t)` (joint positions and velocities, t from 0 to
/// `lift_duration`) at the control period `control_dt`, then holds the last reference for
/// `settings.hold_time`, monitoring the grasp throughout. Stops early once the object is lost.
pub fn lift_and_hold(
    world: &mut SimWorld,
    arm: &mut SimArm,
    object: usize,
    reference: &dyn Fn(f64) -> (Vec<f64>, Vec<f64>),
    lift_duration: f64,
    control_dt: f64,
    settings: GraspSettings,
) -> Result<GraspReport, SimError> {
    if !(lift_duration.is_finite() && lift_duration >= 0.0) {
        return Err(SimError::Invalid {
            what: "lift".into(),
            problems: vec![format!("lift_duration must be >= 0, got {lift_duration}")],
        });
    }
    if !(settings.hold_time.is_finite() && settings.hold_time >= 0.0) {
        return Err(SimError::Invalid {
            what: "grasp settings".into(),
            problems: vec![format!(
                "hold_time must be >= 0, got {}",
                settings.hold_time
            )],
        });
    }
    let hold = settings.hold_time;
    let mut monitor = GraspMonitor::start(world, arm, object, settings)?;
    let ticks_lift = (lift_duration / control_dt).ceil() as u64;
    let ticks_hold = (hold / control_dt).ceil() as u64;
    let (q_end, _) = reference(lift_duration);
    let zero = vec![0.0; q_end.len()];
    for k in 1..=ticks_lift + ticks_hold {
        if k <= ticks_lift {
            let t = (k as f64 * control_dt).min(lift_duration);
            let (q, v) = reference(t);
            arm.command(&q, &v)?;
        } else {
            arm.command(&q_end, &zero)?;
        }
        arm.step(world, control_dt)?;
        if !monitor.update(world, arm) {
            break;
        }
    }
    Ok(monitor.finish(world))
}

#[cfg(test)]
mod tests {
    use super::swing_angle;
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn a_turn_about_the_symmetry_axis_is_not_a_swing() {
        let x = Vector3::x();
        let twist = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.9);
        assert!(swing_angle(&twist, &x) < 1e-12);
        let swing = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.3);
        assert!((swing_angle(&swing, &x) - 0.3).abs() < 1e-12);
        // Swing after twist: only the swing counts.
        assert!((swing_angle(&(swing * twist), &x) - 0.3).abs() < 1e-12);
        // A half turn across the axis is all swing.
        let flip = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
        assert!((swing_angle(&flip, &x) - std::f64::consts::PI).abs() < 1e-9);
    }
}
