//! The simulated arm, behind one API (`command` → `step` → `read`):
//! - [`ArmKind::Multibody`]: the URDF loaded by rapier3d-urdf as a rapier multibody (reduced
//!   coordinates), root fixed, every joint a PD motor (rapier's force-based implicit spring-damper)
//!   with a force limit equal to the URDF effort, following `q_r` and `qdot_r`.
//! - [`ArmKind::Kinematic`]: an ideal position-controlled arm. Every link is a kinematic
//!   (position-based) body moved to the forward kinematics of the reference each physics step:
//!   it follows exactly and pushes whatever it touches. This is how an industrial position-
//!   controlled arm (AUBO-i3, DENSO VS-6556) behaves at these loads, and it is cheaper.
//!
//! Timing. The controller calls `command(q_r, qdot_r)` then `step(dt)`: the command is the
//! reference for the end of that `dt`. Physics steps (`WorldSettings::physics_dt`) that end
//! inside the interval get a cubic Hermite interpolation between the previous reference and this
//! one (position and velocity), so the physics step may be shorter or longer than the control
//! tick. When it is longer, some `step` calls run no physics step and `read` returns the state at
//! the last physics step ([`SimArm::state_time`]).
//!
//! Gains (multibody). Panda: kp = [4500, 4500, 3500, 3500, 2000, 2000, 2000] N·m/rad, kv = kp/10,
//! the gains measured in `/work/shared/notes/simulation.md` (0.008 rad tracking error on a 3 s
//! path without gravity compensation). Other arms: kp_i = effort_i / 0.02 rad, kv = kp/10, so the
//! P term reaches the URDF effort at a 20 mrad error: the motors saturate only on gross errors
//! (a collision), never in normal tracking; Panda's table is close to that rule on the big joints
//! (87 N·m / 4500 = 19 mrad). `qdot_r` is fed forward through the damper (kv (qdot_r − qdot)), so
//! a constant-velocity reference is followed without lag.
//!
//! Gravity compensation (default on): arm and tool links get gravity scale 0, the ideal model-
//! based compensation every arm controller runs. The payload (a held object) is not compensated.
//! With it off, gravity loads the PD motors and their effort limits.

use super::gripper::{SimTool, ToolSpec};
use super::world::{invalid, rapier_shape, Owner, SimWorld};
use super::{check_finite, from_rapier, groups, to_rapier, SimError};
use crate::kinematics::{base_T_link_at, forward_kinematics, Data};
use crate::model::{JointKind, RobotModel, ShapeGeometry};
use crate::spatial::Pose;
use rapier3d::prelude::{
    ColliderBuilder, JointAxis, MotorModel, MultibodyJointHandle, RigidBodyBuilder, RigidBodyHandle,
};
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ArmKind {
    Multibody,
    Kinematic,
}

/// PD gains per joint: kp in N·m/rad (N/m), kv in N·m·s/rad (N·s/m).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ArmGains {
    pub kp: Vec<f64>,
    pub kv: Vec<f64>,
}

/// Error at which the P term of the rule-based gains reaches the effort limit (rad).
pub const SATURATION_ERROR: f64 = 0.02;

impl ArmGains {
    /// The gains this module uses for a model (see the module docs for why).
    pub fn for_model(model: &RobotModel) -> Result<ArmGains, SimError> {
        if model.name == "panda" && model.dof() == 7 {
            let kp = vec![4500.0, 4500.0, 3500.0, 3500.0, 2000.0, 2000.0, 2000.0];
            let kv = kp.iter().map(|k| k / 10.0).collect();
            return Ok(ArmGains { kp, kv });
        }
        let efforts = urdf_efforts(model)?;
        let kp: Vec<f64> = efforts.iter().map(|e| e / SATURATION_ERROR).collect();
        let kv = kp.iter().map(|k| k / 10.0).collect();
        Ok(ArmGains { kp, kv })
    }

    fn problems(&self, dof: usize) -> Vec<String> {
        let mut p = Vec::new();
        if self.kp.len() != dof || self.kv.len() != dof {
            p.push(format!(
                "gains: expected {dof} kp and kv, got {} and {}",
                self.kp.len(),
                self.kv.len()
            ));
        }
        for (i, (kp, kv)) in self.kp.iter().zip(&self.kv).enumerate() {
            if !(kp.is_finite() && *kp > 0.0) {
                p.push(format!("gains.kp[{i}] must be > 0, got {kp}"));
            }
            if !(kv.is_finite() && *kv >= 0.0) {
                p.push(format!("gains.kv[{i}] must be >= 0, got {kv}"));
            }
        }
        p
    }
}

fn urdf_efforts(model: &RobotModel) -> Result<Vec<f64>, SimError> {
    model
        .limits
        .iter()
        .enumerate()
        .map(|(i, l)| {
            l.effort.ok_or_else(|| SimError::Robot {
                robot: model.name.clone(),
                problem: format!(
                    "joint '{}' has no effort limit in the URDF; give ArmSettings::effort_limits",
                    model.joint_names[i]
                ),
            })
        })
        .collect()
}

#[derive(Debug, Clone, PartialEq)]
pub struct ArmSettings {
    pub kind: ArmKind,
    /// None: [`ArmGains::for_model`].
    pub gains: Option<ArmGains>,
    /// None: the URDF efforts. Lower values model torque saturation.
    pub effort_limits: Option<Vec<f64>>,
    pub gravity_compensation: bool,
    /// Friction of the link surfaces.
    pub link_friction: f64,
}

impl Default for ArmSettings {
    fn default() -> Self {
        ArmSettings {
            kind: ArmKind::Multibody,
            gains: None,
            effort_limits: None,
            gravity_compensation: true,
            link_friction: 0.5,
        }
    }
}

impl ArmSettings {
    pub fn kinematic() -> ArmSettings {
        ArmSettings {
            kind: ArmKind::Kinematic,
            ..ArmSettings::default()
        }
    }
}

/// Tracking of the reference since the arm was created (or [`SimArm::reset_stats`]), sampled at
/// every physics step: error = reference − measured, at the end of the step.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TrackingStats {
    pub samples: u64,
    pub max_abs_error: Vec<f64>,
    sum_sq_error: Vec<f64>,
    lag_num: Vec<f64>,
    lag_den: Vec<f64>,
    /// Physics steps in which the PD law (kp e + kv ė, evaluated at the start of the step) asked
    /// for more than the effort limit: the motor was saturated.
    pub saturated_steps: Vec<u64>,
    /// Commands outside the position limits or above the velocity limits (executed anyway:
    /// nothing is clamped silently; the multibody's joint limits still hold).
    pub limit_violations: u64,
    pub first_limit_violation: Option<String>,
}

impl TrackingStats {
    fn new(dof: usize) -> TrackingStats {
        TrackingStats {
            samples: 0,
            max_abs_error: vec![0.0; dof],
            sum_sq_error: vec![0.0; dof],
            lag_num: vec![0.0; dof],
            lag_den: vec![0.0; dof],
            saturated_steps: vec![0; dof],
            limit_violations: 0,
            first_limit_violation: None,
        }
    }

    pub fn rms_error(&self) -> Vec<f64> {
        let n = self.samples.max(1) as f64;
        self.sum_sq_error.iter().map(|s| (s / n).sqrt()).collect()
    }

    /// The largest error over all joints and samples.
    pub fn max_error(&self) -> f64 {
        self.max_abs_error.iter().copied().fold(0.0, f64::max)
    }

    /// Tracking lag per joint (s): the least-squares delay τ with q(t) ≈ q_r(t − τ), i.e.
    /// τ = Σ (q_r − q) qdot_r / Σ qdot_r². 0 where the joint did not move.
    pub fn lag(&self) -> Vec<f64> {
        self.lag_num
            .iter()
            .zip(&self.lag_den)
            .map(|(n, d)| if *d > 1e-12 { n / d } else { 0.0 })
            .collect()
    }
}

/// What one `step` did.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StepReport {
    pub physics_steps: u32,
    /// Largest |q_ref − q| over the joints at the end of the last physics step (rad or m).
    pub tracking_error: f64,
}

enum Backend {
    Multibody { joints: Vec<MultibodyJointHandle> },
    Kinematic,
}

/// The simulated arm. Handles point into a [`SimWorld`]; pass the same world to every call.
pub struct SimArm {
    pub model: RobotModel,
    data: Data,
    kind: ArmKind,
    backend: Backend,
    world_T_base: Pose,
    /// Rigid body per `model.links` entry.
    link_bodies: Vec<RigidBodyHandle>,
    /// The body that carries the flange, and the flange in it (the flange link itself unless the
    /// loader merged it away).
    flange_body: RigidBodyHandle,
    body_T_flange: Pose,
    gains: ArmGains,
    efforts: Vec<f64>,
    gravity_compensation: bool,
    /// Reference at `t_prev` (the end of the last `step` call) and the pending command.
    q_prev: Vec<f64>,
    qdot_prev: Vec<f64>,
    q_cmd: Vec<f64>,
    qdot_cmd: Vec<f64>,
    /// Control clock (s): the sum of `step` lengths, from the world time at creation.
    t_ctrl: f64,
    /// Kinematic backend: the joint state applied at the last physics step.
    q_kin: Vec<f64>,
    qdot_kin: Vec<f64>,
    stats: TrackingStats,
    pub tool: Option<SimTool>,
}

fn hermite(q0: f64, v0: f64, q1: f64, v1: f64, h: f64, s: f64) -> (f64, f64) {
    // s in [0, 1] over an interval of length h.
    let (s2, s3) = (s * s, s * s * s);
    let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
    let h10 = s3 - 2.0 * s2 + s;
    let h01 = -2.0 * s3 + 3.0 * s2;
    let h11 = s3 - s2;
    let q = h00 * q0 + h10 * h * v0 + h01 * q1 + h11 * h * v1;
    let d00 = 6.0 * s2 - 6.0 * s;
    let d10 = 3.0 * s2 - 4.0 * s + 1.0;
    let d01 = -6.0 * s2 + 6.0 * s;
    let d11 = 3.0 * s2 - 2.0 * s;
    let v = (d00 * q0 + d01 * q1) / h + d10 * v0 + d11 * v1;
    (q, v)
}

impl SimArm {
    /// Builds the arm at `world_T_base` in configuration `q0` (at rest).
    pub fn new(
        world: &mut SimWorld,
        model: &RobotModel,
        world_T_base: &Pose,
        q0: &[f64],
        settings: &ArmSettings,
    ) -> Result<SimArm, SimError> {
        let n = model.dof();
        if q0.len() != n {
            return Err(SimError::WrongDof {
                what: "q0",
                expected: n,
                got: q0.len(),
            });
        }
        check_finite("q0", q0)?;
        check_finite(
            "world_T_base translation",
            world_T_base.translation.vector.as_slice(),
        )?;
        let gains = match &settings.gains {
            Some(g) => g.clone(),
            None => ArmGains::for_model(model)?,
        };
        let efforts = match &settings.effort_limits {
            Some(e) => e.clone(),
            None if settings.kind == ArmKind::Kinematic => {
                urdf_efforts(model).unwrap_or_else(|_| vec![f64::INFINITY; n])
            }
            None => urdf_efforts(model)?,
        };
        let mut p = gains.problems(n);
        if efforts.len() != n {
            p.push(format!(
                "effort_limits: expected {n} values, got {}",
                efforts.len()
            ));
        }
        for (i, e) in efforts.iter().enumerate() {
            if e.is_nan() || *e <= 0.0 {
                p.push(format!("effort_limits[{i}] must be > 0, got {e}"));
            }
        }
        if !(settings.link_friction.is_finite() && settings.link_friction >= 0.0) {
            p.push(format!(
                "link_friction must be >= 0, got {}",
                settings.link_friction
            ));
        }
        invalid("arm settings", p)?;

        let mut arm = match settings.kind {
            ArmKind::Multibody => Self::new_multibody(world, model, world_T_base, settings)?,
            ArmKind::Kinematic => Self::new_kinematic(world, model, world_T_base, settings)?,
        };
        arm.gains = gains;
        arm.efforts = efforts;
        arm.t_ctrl = world.time();
        arm.set_configuration(world, q0)?;
        Ok(arm)
    }

    fn empty(model: &RobotModel, kind: ArmKind, backend: Backend, world_T_base: &Pose) -> SimArm {
        let n = model.dof();
        SimArm {
            model: model.clone(),
            data: Data::new(model),
            kind,
            backend,
            world_T_base: *world_T_base,
            link_bodies: Vec::new(),
            flange_body: RigidBodyHandle::invalid(),
            body_T_flange: Pose::identity(),
            gains: ArmGains {
                kp: vec![],
                kv: vec![],
            },
            efforts: vec![],
            gravity_compensation: true,
            q_prev: vec![0.0; n],
            qdot_prev: vec![0.0; n],
            q_cmd: vec![0.0; n],
            qdot_cmd: vec![0.0; n],
            t_ctrl: 0.0,
            q_kin: vec![0.0; n],
            qdot_kin: vec![0.0; n],
            stats: TrackingStats::new(n),
            tool: None,
        }
    }

    fn new_kinematic(
        world: &mut SimWorld,
        model: &RobotModel,
        world_T_base: &Pose,
        settings: &ArmSettings,
    ) -> Result<SimArm, SimError> {
        let mut arm = Self::empty(model, ArmKind::Kinematic, Backend::Kinematic, world_T_base);
        arm.gravity_compensation = settings.gravity_compensation;
        let mut data = Data::new(model);
        let q = model.mid_configuration();
        forward_kinematics(model, &mut data, &q).map_err(|e| SimError::Robot {
            robot: model.name.clone(),
            problem: e.to_string(),
        })?;
        for (li, link) in model.links.iter().enumerate() {
            let world_T_link = world_T_base * base_T_link_at(model, &data, li);
            let builder = if link.after_joint.is_none() {
                RigidBodyBuilder::fixed()
            } else {
                RigidBodyBuilder::kinematic_position_based()
            };
            let body = world.physics.bodies.insert(
                builder
                    .pose(to_rapier(&world_T_link))
                    .can_sleep(false)
                    .build(),
            );
            for s in &link.shapes {
                let (shape, fix) = rapier_shape(&s.geometry).ok_or_else(|| SimError::MeshLink {
                    link: link.name.clone(),
                    filename: match &s.geometry {
                        ShapeGeometry::Mesh { filename } => filename.clone(),
                        _ => String::new(),
                    },
                })?;
                let c = ColliderBuilder::new(shape)
                    .position(to_rapier(&s.link_T_shape.to_pose()) * fix)
                    .density(0.0)
                    .friction(settings.link_friction as f32)
                    .collision_groups(groups::robot())
                    .user_data(Owner::RobotLink(li).encode());
                world
                    .physics
                    .colliders
                    .insert_with_parent(c, body, &mut world.physics.bodies);
            }
            arm.link_bodies.push(body);
        }
        arm.flange_body = *arm.link_bodies.last().ok_or_else(|| SimError::Robot {
            robot: model.name.clone(),
            problem: "the chain has no links".into(),
        })?;
        Ok(arm)
    }

    fn new_multibody(
        world: &mut SimWorld,
        model: &RobotModel,
        world_T_base: &Pose,
        settings: &ArmSettings,
    ) -> Result<SimArm, SimError> {
        let urdf = &model.urdf;
        let robot_err = |problem: String| SimError::Robot {
            robot: model.name.clone(),
            problem,
        };
        for link in &model.links {
            for s in &link.shapes {
                if let ShapeGeometry::Mesh { filename } = &s.geometry {
                    return Err(SimError::MeshLink {
                        link: link.name.clone(),
                        filename: filename.clone(),
                    });
                }
            }
        }
        // The loader shifts the URDF root; the base must be the root or fixed to it.
        let root_T_base = root_T_link(urdf, &model.base).map_err(robot_err)?;
        let world_T_root = world_T_base * root_T_base.inverse();
        let options = UrdfLoaderOptions {
            create_colliders_from_collision_shapes: true,
            create_colliders_from_visual_shapes: false,
            apply_imported_mass_props: true,
            enable_joint_collisions: false,
            make_roots_fixed: true,
            shift: to_rapier(&world_T_root),
            collider_blueprint: ColliderBuilder::default()
                .density(0.0)
                .friction(settings.link_friction as f32)
                .collision_groups(groups::robot()),
            // Sleeping arm links ignore new motor targets (measured): never let them sleep.
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false).gravity_scale(
                if settings.gravity_compensation {
                    0.0
                } else {
                    1.0
                },
            ),
            ..UrdfLoaderOptions::default()
        };
        let robot = UrdfRobot::from_robot(urdf, options, std::path::Path::new("."));
        let link_names: Vec<String> = robot
            .links
            .iter()
            .map(|l| urdf.links[l.urdf_link_index].name.clone())
            .collect();
        let joint_names: Vec<String> = robot
            .joints
            .iter()
            .map(|j| urdf.joints[j.source_urdf_joint_index()].name.clone())
            .collect();
        let handles = robot.insert_using_multibody_joints(
            &mut world.physics.bodies,
            &mut world.physics.colliders,
            &mut world.physics.multibody_joints,
            // Self-collision is the planner's job; the published capsules overlap by design.
            UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
        );
        let mut joints = Vec::with_capacity(model.dof());
        for name in &model.joint_names {
            let j = joint_names.iter().position(|n| n == name).ok_or_else(|| {
                robot_err(format!("joint '{name}' was not loaded by rapier3d-urdf"))
            })?;
            let h = handles.joints[j].joint.ok_or_else(|| {
                robot_err(format!(
                    "joint '{name}' could not be inserted in the multibody"
                ))
            })?;
            joints.push(h);
        }
        let mut arm = Self::empty(
            model,
            ArmKind::Multibody,
            Backend::Multibody { joints },
            world_T_base,
        );
        arm.gravity_compensation = settings.gravity_compensation;
        // Collider owners: chain links by their model index, other URDF links after them.
        let mut extra = model.links.len();
        let mut body_of: Vec<Option<RigidBodyHandle>> = vec![None; model.links.len()];
        for (k, lh) in handles.links.iter().enumerate() {
            let owner = match model.link_index(&link_names[k]) {
                Some(li) => {
                    body_of[li] = Some(lh.body);
                    Owner::RobotLink(li)
                }
                None => {
                    extra += 1;
                    Owner::RobotLink(extra - 1)
                }
            };
            for ch in &lh.colliders {
                if let Some(c) = world.physics.colliders.get_mut(ch.handle) {
                    c.user_data = owner.encode();
                }
            }
        }
        // Links the loader squeezed away (empty, fixed to their parent) ride on the nearest
        // loaded ancestor on the chain.
        let mut data = Data::new(model);
        let q = model.mid_configuration();
        forward_kinematics(model, &mut data, &q).map_err(|e| robot_err(e.to_string()))?;
        let mut last: Option<(RigidBodyHandle, Pose)> = None;
        for (li, body) in body_of.iter().enumerate() {
            let base_T_link = base_T_link_at(model, &data, li);
            match *body {
                Some(b) => {
                    arm.link_bodies.push(b);
                    last = Some((b, base_T_link));
                }
                None => {
                    let (b, _) = last.ok_or_else(|| {
                        robot_err(format!("link '{}' has no body", model.links[li].name))
                    })?;
                    arm.link_bodies.push(b);
                }
            }
        }
        let (fb, base_T_fb) = last.ok_or_else(|| robot_err("the chain has no links".into()))?;
        let tip = model.links.len() - 1;
        arm.flange_body = fb;
        arm.body_T_flange = base_T_fb.inverse() * base_T_link_at(model, &data, tip);
        Ok(arm)
    }

    pub fn kind(&self) -> ArmKind {
        self.kind
    }

    pub fn dof(&self) -> usize {
        self.model.dof()
    }

    pub fn world_T_base(&self) -> &Pose {
        &self.world_T_base
    }

    pub fn gains(&self) -> &ArmGains {
        &self.gains
    }

    pub fn effort_limits(&self) -> &[f64] {
        &self.efforts
    }

    /// Lowers (or restores) the motor force limits, e.g. to inject torque saturation.
    pub fn set_effort_limits(&mut self, efforts: &[f64]) -> Result<(), SimError> {
        if efforts.len() != self.dof() {
            return Err(SimError::WrongDof {
                what: "effort_limits",
                expected: self.dof(),
                got: efforts.len(),
            });
        }
        let bad: Vec<String> = efforts
            .iter()
            .enumerate()
            .filter(|(_, e)| e.is_nan() || **e <= 0.0)
            .map(|(i, e)| format!("effort_limits[{i}] must be > 0, got {e}"))
            .collect();
        invalid("effort limits", bad)?;
        self.efforts = efforts.to_vec();
        Ok(())
    }

    pub fn gravity_compensation(&self) -> bool {
        self.gravity_compensation
    }

    /// The rigid body carrying the flange and `body_T_flange`.
    pub fn flange_body(&self) -> (RigidBodyHandle, Pose) {
        (self.flange_body, self.body_T_flange)
    }

    /// Rigid body per `model.links` entry (several entries share one when the loader merged
    /// empty fixed links).
    pub fn link_bodies(&self) -> &[RigidBodyHandle] {
        &self.link_bodies
    }

    /// Sets the joint positions at once, at rest (an episode start; not a motion), and makes
    /// that configuration the current reference.
    pub fn set_configuration(&mut self, world: &mut SimWorld, q: &[f64]) -> Result<(), SimError> {
        self.check_len("q", q)?;
        check_finite("q", q)?;
        match &self.backend {
            Backend::Kinematic => {
                self.q_kin = q.to_vec();
                self.qdot_kin = vec![0.0; q.len()];
                self.place_kinematic(world, q, true)?;
            }
            Backend::Multibody { joints } => {
                let mb_joints = &mut world.physics.multibody_joints;
                let (mb, _) = mb_joints
                    .get_mut(joints[0])
                    .ok_or_else(|| SimError::Robot {
                        robot: self.model.name.clone(),
                        problem: "multibody vanished from the world".into(),
                    })?;
                let mut disp = vec![0.0f32; mb.ndofs()];
                for (i, h) in joints.iter().enumerate() {
                    let (mb, link_id) = mb_joints.get(*h).expect("joint of this multibody");
                    let link = mb.link(link_id).expect("link of this multibody");
                    let cur = joint_coordinate(link.joint().coords(), self.model.kinds[i]);
                    disp[link.assembly_id()] = (q[i] as f32) - cur;
                }
                let (mb, _) = mb_joints.get_mut(joints[0]).expect("multibody");
                mb.apply_displacements(&disp);
                mb.generalized_velocity_mut().fill(0.0);
                // Read the root pose from its (fixed) body: with `false` the root falls back to its
                // joint frame, the identity, and the loader's shift to world_T_base is lost.
                mb.forward_kinematics(&world.physics.bodies, true);
                mb.update_rigid_bodies(&mut world.physics.bodies, true);
                for &b in &self.link_bodies {
                    if let Some(rb) = world.physics.bodies.get_mut(b) {
                        rb.set_linvel(rapier3d::math::Vector::ZERO, true);
                        rb.set_angvel(rapier3d::math::Vector::ZERO, true);
                    }
                }
            }
        }
        self.q_prev = q.to_vec();
        self.qdot_prev = vec![0.0; q.len()];
        self.q_cmd = q.to_vec();
        self.qdot_cmd = vec![0.0; q.len()];
        if let Some(tool) = &mut self.tool {
            tool.after_teleport(world);
        }
        Ok(())
    }

    fn check_len(&self, what: &'static str, v: &[f64]) -> Result<(), SimError> {
        if v.len() != self.dof() {
            return Err(SimError::WrongDof {
                what,
                expected: self.dof(),
                got: v.len(),
            });
        }
        Ok(())
    }

    fn place_kinematic(
        &mut self,
        world: &mut SimWorld,
        q: &[f64],
        teleport: bool,
    ) -> Result<(), SimError> {
        forward_kinematics(&self.model, &mut self.data, q).map_err(|e| SimError::Robot {
            robot: self.model.name.clone(),
            problem: e.to_string(),
        })?;
        for (li, link) in self.model.links.iter().enumerate() {
            if link.after_joint.is_none() {
                continue;
            }
            let mut p =
                to_rapier(&(self.world_T_base * base_T_link_at(&self.model, &self.data, li)));
            let rb = &mut world.physics.bodies[self.link_bodies[li]];
            // q and −q are the same rotation, but rapier derives the body's velocity from
            // next · current⁻¹ by the angle 2·atan2(|v|, w): across a sign flip of the FK
            // quaternion that is a turn of nearly 2π in one step, and whatever is jointed to
            // the link (a sealed suction cup's object) is flung at tens of m/s. Keep the
            // quaternion on the current one's side.
            if rb.position().rotation.dot(p.rotation) < 0.0 {
                p.rotation = -p.rotation;
            }
            if teleport {
                rb.set_position(p, true);
            }
            rb.set_next_kinematic_position(p);
        }
        Ok(())
    }

    /// The reference for the end of the next `step`: positions and velocities (rad, rad/s or
    /// m, m/s). Counted as a limit violation when outside the URDF limits (not clamped).
    pub fn command(&mut self, q_r: &[f64], qdot_r: &[f64]) -> Result<(), SimError> {
        self.check_len("q_r", q_r)?;
        self.check_len("qdot_r", qdot_r)?;
        check_finite("q_r", q_r)?;
        check_finite("qdot_r", qdot_r)?;
        for i in 0..self.dof() {
            let l = &self.model.limits[i];
            let vmax = l.velocity.unwrap_or(f64::INFINITY);
            let problem = if !l.contains(q_r[i]) {
                Some(format!(
                    "joint '{}': q_r = {} outside [{}, {}]",
                    self.model.joint_names[i], q_r[i], l.lower, l.upper
                ))
            } else if qdot_r[i].abs() > vmax * (1.0 + 1e-9) {
                Some(format!(
                    "joint '{}': |qdot_r| = {} above {}",
                    self.model.joint_names[i],
                    qdot_r[i].abs(),
                    vmax
                ))
            } else {
                None
            };
            if let Some(p) = problem {
                self.stats.limit_violations += 1;
                self.stats.first_limit_violation.get_or_insert(p);
                break;
            }
        }
        self.q_cmd.copy_from_slice(q_r);
        self.qdot_cmd.copy_from_slice(qdot_r);
        Ok(())
    }

    /// Advances the control clock by `dt`, running every physics step that ends inside it.
    pub fn step(&mut self, world: &mut SimWorld, dt: f64) -> Result<StepReport, SimError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SimError::BadStep(dt));
        }
        let h = world.physics_dt();
        let t0 = self.t_ctrl;
        let t1 = t0 + dt;
        let mut report = StepReport {
            physics_steps: 0,
            tracking_error: 0.0,
        };
        let n = self.dof();
        let mut q_ref = vec![0.0; n];
        let mut v_ref = vec![0.0; n];
        // Physics steps end at multiples of h; run those with end time <= t1 (1e-9 h slack
        // against rounding in the control clock).
        while world.next_step_time() <= t1 + 1e-9 * h {
            let t_end = world.next_step_time();
            if (t1 - t_end).abs() <= 1e-9 * h {
                // The step ends with the control tick: the reference is the command itself.
                q_ref.copy_from_slice(&self.q_cmd);
                v_ref.copy_from_slice(&self.qdot_cmd);
            } else {
                let s = ((t_end - t0) / dt).clamp(0.0, 1.0);
                for i in 0..n {
                    let (q, v) = hermite(
                        self.q_prev[i],
                        self.qdot_prev[i],
                        self.q_cmd[i],
                        self.qdot_cmd[i],
                        dt,
                        s,
                    );
                    q_ref[i] = q;
                    v_ref[i] = v;
                }
            }
            self.physics_step(world, &q_ref, &v_ref)?;
            report.physics_steps += 1;
            let (q, _) = self.read(world);
            let mut worst = 0.0f64;
            for i in 0..n {
                let e = q_ref[i] - q[i];
                worst = worst.max(e.abs());
                self.stats.max_abs_error[i] = self.stats.max_abs_error[i].max(e.abs());
                self.stats.sum_sq_error[i] += e * e;
                self.stats.lag_num[i] += e * v_ref[i];
                self.stats.lag_den[i] += v_ref[i] * v_ref[i];
            }
            self.stats.samples += 1;
            report.tracking_error = worst;
        }
        // Snap the control clock to the physics clock when they agree, against float drift.
        self.t_ctrl = if (t1 - world.time()).abs() <= 1e-9 * h {
            world.time()
        } else {
            t1
        };
        self.q_prev.copy_from_slice(&self.q_cmd);
        self.qdot_prev.copy_from_slice(&self.qdot_cmd);
        Ok(report)
    }

    fn physics_step(
        &mut self,
        world: &mut SimWorld,
        q_ref: &[f64],
        v_ref: &[f64],
    ) -> Result<(), SimError> {
        match &self.backend {
            Backend::Kinematic => {
                self.place_kinematic(world, q_ref, false)?;
                self.q_kin.copy_from_slice(q_ref);
                self.qdot_kin.copy_from_slice(v_ref);
            }
            Backend::Multibody { joints } => {
                let joints = joints.clone();
                let (q, qdot) = self.read(world);
                for (i, h) in joints.iter().enumerate() {
                    let (kp, kv, effort) = (self.gains.kp[i], self.gains.kv[i], self.efforts[i]);
                    let demand = kp * (q_ref[i] - q[i]) + kv * (v_ref[i] - qdot[i]);
                    if demand.abs() > effort {
                        self.stats.saturated_steps[i] += 1;
                    }
                    let axis = joint_axis(self.model.kinds[i]);
                    let (mb, link_id) = world
                        .physics
                        .multibody_joints
                        .get_mut(*h)
                        .expect("joint of this multibody");
                    let link = mb.link_mut(link_id).expect("link of this multibody");
                    link.joint
                        .data
                        .set_motor(axis, q_ref[i] as f32, v_ref[i] as f32, kp as f32, kv as f32)
                        .set_motor_model(axis, MotorModel::ForceBased)
                        .set_motor_max_force(axis, effort.min(f32::MAX as f64) as f32);
                }
            }
        }
        world.step();
        if let Some(tool) = &mut self.tool {
            tool.after_step(world);
        }
        Ok(())
    }

    /// Joint positions and velocities at the last physics step (the encoders).
    pub fn read(&self, world: &SimWorld) -> (Vec<f64>, Vec<f64>) {
        match &self.backend {
            Backend::Kinematic => (self.q_kin.clone(), self.qdot_kin.clone()),
            Backend::Multibody { joints } => {
                let mut q = Vec::with_capacity(joints.len());
                let mut qdot = Vec::with_capacity(joints.len());
                for (i, h) in joints.iter().enumerate() {
                    match world.physics.multibody_joints.get(*h) {
                        Some((mb, link_id)) => {
                            let link = mb.link(link_id).expect("link of this multibody");
                            q.push(
                                joint_coordinate(link.joint().coords(), self.model.kinds[i]) as f64
                            );
                            qdot.push(mb.joint_velocity(link)[0] as f64);
                        }
                        None => {
                            q.push(f64::NAN);
                            qdot.push(f64::NAN);
                        }
                    }
                }
                (q, qdot)
            }
        }
    }

    /// World time of the state [`Self::read`] returns (s).
    pub fn state_time(&self, world: &SimWorld) -> f64 {
        world.time()
    }

    /// The control clock (s).
    pub fn control_time(&self) -> f64 {
        self.t_ctrl
    }

    /// `world_T_link` of every chain link, from the physics bodies.
    pub fn link_poses(&self, world: &SimWorld) -> Vec<(String, Pose)> {
        let (q, _) = self.read(world);
        let mut data = Data::new(&self.model);
        let fk_ok = forward_kinematics(&self.model, &mut data, &q).is_ok();
        let mut out = Vec::with_capacity(self.model.links.len());
        let mut last: Option<(RigidBodyHandle, Pose)> = None;
        for (li, link) in self.model.links.iter().enumerate() {
            let b = self.link_bodies[li];
            let world_T_body = from_rapier(world.physics.bodies[b].position());
            let pose = match last {
                // A merged link: its body's pose times the constant offset from FK.
                Some((lb, base_T_lb)) if lb == b && fk_ok => {
                    world_T_body * base_T_lb.inverse() * base_T_link_at(&self.model, &data, li)
                }
                _ => {
                    if fk_ok {
                        last = Some((b, base_T_link_at(&self.model, &data, li)));
                    }
                    world_T_body
                }
            };
            out.push((link.name.clone(), pose));
        }
        out
    }

    /// `world_T_flange` from the physics body.
    pub fn flange_pose(&self, world: &SimWorld) -> Pose {
        from_rapier(world.physics.bodies[self.flange_body].position()) * self.body_T_flange
    }

    /// `world_T_tcp` (the model's TCP offset on the simulated flange).
    pub fn tcp_pose(&self, world: &SimWorld) -> Pose {
        self.flange_pose(world) * self.model.flange_T_tcp()
    }

    /// `base_T_flange` from the physics body (what the robot controller reports).
    pub fn base_T_flange(&self, world: &SimWorld) -> Pose {
        self.world_T_base.inverse() * self.flange_pose(world)
    }

    pub fn stats(&self) -> &TrackingStats {
        &self.stats
    }

    pub fn reset_stats(&mut self) {
        let limit = (
            self.stats.limit_violations,
            self.stats.first_limit_violation.clone(),
        );
        self.stats = TrackingStats::new(self.dof());
        self.stats.limit_violations = limit.0;
        self.stats.first_limit_violation = limit.1;
    }

    /// Attaches a tool to the flange at the model's TCP (replaces no tool: one tool per arm).
    pub fn attach_tool(&mut self, world: &mut SimWorld, spec: &ToolSpec) -> Result<(), SimError> {
        if self.tool.is_some() {
            return Err(SimError::Invalid {
                what: "tool".into(),
                problems: vec!["the arm already has a tool".into()],
            });
        }
        let flange_T_tcp = self.model.flange_T_tcp();
        let tool = SimTool::attach(world, self, spec, &flange_T_tcp)?;
        self.tool = Some(tool);
        Ok(())
    }
}

fn joint_axis(kind: JointKind) -> JointAxis {
    match kind {
        JointKind::Prismatic => JointAxis::LinX,
        _ => JointAxis::AngX,
    }
}

fn joint_coordinate(coords: rapier3d::math::SpatialVector, kind: JointKind) -> f32 {
    match kind {
        JointKind::Prismatic => coords[0],
        _ => coords[3],
    }
}

/// `root_T_link` for a link fixed to the URDF root through fixed joints only.
fn root_T_link(urdf: &urdf_rs::Robot, link: &str) -> Result<Pose, String> {
    let mut pose = Pose::identity();
    let mut cur = link.to_string();
    let mut guard = 0;
    while let Some(j) = urdf.joints.iter().find(|j| j.child.link == cur) {
        if j.joint_type != urdf_rs::JointType::Fixed {
            return Err(format!(
                "the base link '{link}' moves with joint '{}': the multibody arm needs the base \
                 fixed to the URDF root",
                j.name
            ));
        }
        let o = &j.origin;
        let parent_T_child = Pose::from_parts(
            nalgebra::Translation3::new(o.xyz[0], o.xyz[1], o.xyz[2]),
            crate::spatial::rotation_from_rpy(o.rpy.0),
        );
        pose = parent_T_child * pose;
        cur = j.parent.link.clone();
        guard += 1;
        if guard > urdf.joints.len() {
            return Err(format!("kinematic loop above link '{link}'"));
        }
    }
    Ok(pose)
}
