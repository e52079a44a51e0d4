//! One simulated episode: a bin of objects dropped and settled, the cell's arm, tool and camera,
//! and the pick controller of `cell::controller` running closed loop against them until the
//! bin is empty or the controller stops. [`SimCell`] is the controller's [`CellIo`]: it streams
//! the controller's q_r, qdot_r to the joint motors at the controller rate, reads the encoders
//! back, captures with the simulated RGB-D camera, and keeps the truth the controller cannot
//! see (which object is really held, contacts with the bin, limit violations) for the report.

use super::arm::{ArmKind, ArmSettings, SimArm};
use super::camera::SimCamera;
use super::faults::{FaultConfig, FaultInjector, FaultStats, SlipEvent};
use super::gripper::{GraspMonitor, GraspSettings, SimTool};
use super::perceive::{
    arm_for_cell, cell_for_sensor, object_spec, sim_camera, to_perception, tool_spec,
    world_for_cell, ObjectPhysics, SensorSettings,
};
use super::world::{DropSettings, Owner, SimWorld, WorldSettings};
use super::SimError;
use crate::cell::{
    collision_scene, plan_settings, run_controller, Cell, CellIo, ControllerSettings, Execution,
    GripSensor, IoError, Perception, PickOutcome, RunReport, StopReason,
};
use crate::trajectory::Trajectory;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::ops::Range;
use std::time::Instant;

/// Everything that defines an episode besides the cell.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EpisodeSettings {
    pub seed: u64,
    /// Objects dropped into the bin.
    pub objects: usize,
    pub drop: DropSettings,
    pub world: WorldSettings,
    pub arm: ArmKind,
    pub sensor: SensorSettings,
    /// The grasp check: slip limits and the hold time counted from the grip to the release.
    pub grasp: GraspSettings,
    /// Least time given to the gripper to close or open (s); a parallel jaw gets at least its
    /// full stroke at finger speed plus 0.15 s.
    pub grip_time: f64,
    /// A parallel jaw whose pads stay further apart than this after closing holds something
    /// (the finger-travel sensor; m).
    pub min_grip_opening: f64,
    /// ... unless they closed by less than this from the open width (m): a jaw stalled where it
    /// started has its fingertips on something, not an object between its pads.
    pub min_grip_travel: f64,
    /// Robot–bin contacts deeper than this count as collisions (m).
    pub collision_depth: f64,
    /// Controller budget.
    pub max_attempts: u32,
    pub max_time: f64,
    /// Base-joint turn from the view configuration to the place configuration (rad).
    pub place_turn: f64,
    pub faults: FaultConfig,
    /// Write every perception call (`perception_<seed>_<n>.json` + raw f32 depth) here, to
    /// replay it with `pickcell grasps` / `pickcell plan`.
    #[serde(skip)]
    pub dump_perception: Option<std::path::PathBuf>,
}

impl EpisodeSettings {
    pub fn new(seed: u64, objects: usize) -> EpisodeSettings {
        EpisodeSettings {
            seed,
            objects,
            drop: DropSettings {
                seed,
                ..DropSettings::default()
            },
            world: WorldSettings::default(),
            arm: ArmKind::Multibody,
            sensor: SensorSettings::default(),
            grasp: GraspSettings::default(),
            grip_time: 0.4,
            min_grip_opening: 0.002,
            min_grip_travel: 0.0005,
            collision_depth: 0.0005,
            max_attempts: 0,
            max_time: 0.0,
            place_turn: 1.0,
            faults: FaultConfig::default(),
            dump_perception: None,
        }
    }
}

/// What happened to one attempt in truth.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AttemptTruth {
    pub attempt: u32,
    /// The simulated object gripped: between the fingers (or on the cup) after closing, or, for
    /// a jaw, the first to come between both fingers while they stayed closed (a finger that
    /// closed on a moving or pushed object reaches it a little later).
    pub object: Option<usize>,
    /// Held from the grip to the release within the slip limits, for at least the hold time.
    pub success: bool,
    pub cause: String,
    /// The object moved in the grasp beyond the grasp check's slip limits.
    pub slipped: bool,
    /// Why the grasp check failed, in words.
    pub detail: String,
    /// Largest drift (mm) and turn (degrees, not counting turns about a symmetry axis) of the
    /// held object relative to the TCP from the grip to the release.
    pub max_slip_mm: Option<f64>,
    pub max_turn_deg: Option<f64>,
    /// Time from the grip (the object gripped, or the end of closing when none was) to the
    /// release (s).
    pub held_for: f64,
    /// How long after the end of closing the object came between both fingers (s; 0 when it
    /// already was).
    pub gripped_late_s: Option<f64>,
    /// The held object's origin in the TCP frame when gripped (mm).
    pub tcp_T_object_mm: Option<[f64; 3]>,
    /// World position of the held object when gripped (m).
    pub object_at_grip: Option<[f64; 3]>,
    /// The simulated object behind the detection the controller picked (None when its id was
    /// not one the capture made, e.g. injected garbage).
    pub target: Option<usize>,
    /// World position of the target at the last perception before the grip (m).
    pub target_at_perception: Option<[f64; 3]>,
    /// Distance between the controller's estimate of the object position and the target where
    /// it lay when perceived (mm): perception plus hand-eye error.
    pub estimate_error_mm: Option<f64>,
    /// How far the held object moved between that perception and the end of closing (mm): the
    /// approach or the closing fingers pushed it.
    pub moved_before_grip_mm: Option<f64>,
    /// Detection id → simulated object, and object positions, at the last perception before
    /// the grip.
    #[serde(skip)]
    perceived: Perceived,
    /// The controller's view of the same attempt.
    pub controller_outcome: String,
    /// The grasp the controller used and which alternative of it (`as_detected`, `tilted`, ...).
    pub grasp: String,
    /// Depth points no model explains inside the open tool along the final approach the
    /// controller chose (0 unless nothing without them planned).
    pub unexplained_depth_points: usize,
    pub variant: String,
    pub cycle_time: f64,
    pub compute_time: f64,
}

#[derive(Debug, Clone, Default, PartialEq)]
struct Perceived {
    detections: Vec<usize>,
    positions: Vec<Option<[f64; 3]>>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Collision {
    pub time: f64,
    pub robot_part: String,
    pub other: String,
    pub depth_mm: f64,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EpisodeReport {
    pub cell: String,
    pub seed: u64,
    pub objects: usize,
    /// Objects that reached the place pose held.
    pub placed: usize,
    pub remaining_in_bin: usize,
    pub attempts: usize,
    pub successes: usize,
    /// Successes over attempts; None (JSON null) for an episode without attempts, which has no
    /// success rate.
    pub success_rate: Option<f64>,
    pub failures_by_cause: BTreeMap<String, usize>,
    /// Attempts whose object moved in the grasp beyond the slip limits (held or not).
    pub slipped: usize,
    pub reviews: u32,
    /// Objects nudged away from a wall when no grasp planned.
    pub nudges: u32,
    pub perception_failures: u32,
    /// Robot–bin (and table) contact events during execution.
    pub collisions: usize,
    pub collision_events: Vec<Collision>,
    pub limit_violations: u64,
    pub first_limit_violation: Option<String>,
    /// Simulated seconds per successful pick, over the run (None without a success).
    pub mean_cycle_time: Option<f64>,
    /// Wall seconds of perception and planning per attempt (None without an attempt).
    pub compute_time_per_pick: Option<f64>,
    /// Simulated and wall seconds of the closed-loop run (from the start-up hold to the stop).
    pub sim_time: f64,
    pub wall_time: f64,
    /// Wall seconds before it: building the world, dropping and settling the objects (not in
    /// `sim_time` nor in the real-time factor).
    pub setup_wall_time: f64,
    pub real_time_factor: f64,
    pub max_joint_tracking_error: f64,
    pub stop: StopReason,
    pub faults: FaultStats,
    pub attempts_detail: Vec<AttemptTruth>,
    /// The controller's state changes.
    pub events: Vec<crate::cell::Event>,
}

/// The simulated cell as the controller's I/O.
pub struct SimCell<'a> {
    pub world: SimWorld,
    pub arm: SimArm,
    pub camera: SimCamera,
    /// The cell as built (true camera mount), used to convert captures.
    cell: &'a Cell,
    settings: &'a EpisodeSettings,
    rng: ChaCha8Rng,
    faults: FaultInjector,
    /// Truth of the current grasp.
    monitor: Option<GraspMonitor>,
    /// End of the last close (world time), until the release.
    grip_time: Option<f64>,
    /// When the held object was gripped (world time): the end of closing, or later for a jaw
    /// that closed with no object between both fingers yet.
    gripped_at: Option<f64>,
    /// A jaw closed on nothing between both fingers: look for an object that comes between them.
    awaiting_grip: bool,
    pub truths: Vec<AttemptTruth>,
    /// Pairs in contact at the last tick (for counting events, not ticks).
    in_contact: Vec<(Owner, Owner)>,
    pub collisions: Vec<Collision>,
    max_tracking_error: f64,
    last_command: Option<Vec<f64>>,
    /// An injected slip: world time at which it happens.
    pending_slip: Option<(f64, SlipEvent)>,
    /// The jaw force before a slip lowered it.
    restore_force: Option<f64>,
    /// At the last grip: the held object in the TCP frame (mm) and in the world (m).
    grip_offset: Option<([f64; 3], [f64; 3])>,
    /// The last perception's detections and object positions.
    perceived: Perceived,
    /// Those of the last grip.
    perceived_at_grip: Perceived,
    /// Why the last grip took nothing (the seal test's reason, or the fingers' state).
    miss_reason: Option<String>,
    perception_calls: u32,
    attempt: u32,
    /// World time at the start of the closed-loop run (for the progress reports).
    sim_t0: f64,
    /// Told after every release.
    progress: &'a mut dyn FnMut(PickProgress),
}

/// One pick attempt finished, reported while the episode runs (see
/// [`run_episode_with_progress`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PickProgress {
    /// Attempts finished so far in this episode, this one included.
    pub attempts: usize,
    /// Objects placed so far in this episode.
    pub placed: usize,
    /// Whether this attempt placed its object.
    pub success: bool,
    /// Simulated time since the closed-loop run started (s).
    pub sim_time: f64,
}

/// Time the arm holds its start configuration before the controller starts (s).
const STARTUP_TIME: f64 = 0.2;

/// Time after the grip within which an injected slip happens (s): the lift and the transfer.
const SLIP_WINDOW: f64 = 3.0;

fn io(e: SimError) -> IoError {
    IoError {
        device: "simulator",
        message: e.to_string(),
    }
}

fn owner_name(arm: &SimArm, o: Owner) -> String {
    match o {
        Owner::RobotLink(i) => arm
            .model
            .links
            .get(i)
            .map_or_else(|| format!("link {i}"), |l| l.name.clone()),
        Owner::Tool(i) => format!("tool part {i}"),
        Owner::Object(i) => format!("object {i}"),
        other => format!("{other:?}").to_lowercase(),
    }
}

impl SimCell<'_> {
    fn tick(&mut self, q: &[f64], qdot: &[f64], dt: f64) -> Result<(), IoError> {
        self.arm.command(q, qdot).map_err(io)?;
        match &mut self.last_command {
            Some(c) => c.copy_from_slice(q),
            None => self.last_command = Some(q.to_vec()),
        }
        let r = self.arm.step(&mut self.world, dt).map_err(io)?;
        self.max_tracking_error = self.max_tracking_error.max(r.tracking_error);
        if let Some((at, e)) = self.pending_slip {
            if self.world.time() >= at {
                self.pending_slip = None;
                if let Some(f) = e.apply(&mut self.world, &mut self.arm).map_err(io)? {
                    self.restore_force = Some(f);
                }
            }
        }
        if let Some(m) = &mut self.monitor {
            m.update(&self.world, &self.arm);
        } else if self.awaiting_grip {
            let held = self
                .arm
                .tool
                .as_ref()
                .and_then(|t| t.held_object(&self.world));
            if let Some(i) = held {
                self.start_grip(i)?;
            }
        }
        let now: Vec<(Owner, Owner, f64)> = self
            .world
            .robot_scene_contacts(self.settings.collision_depth);
        for (a, b, depth) in &now {
            if !self.in_contact.contains(&(*a, *b)) {
                self.collisions.push(Collision {
                    time: self.world.time(),
                    robot_part: owner_name(&self.arm, *a),
                    other: owner_name(&self.arm, *b),
                    depth_mm: depth * 1e3,
                });
            }
        }
        self.in_contact = now.into_iter().map(|(a, b, _)| (a, b)).collect();
        Ok(())
    }

    /// Object `i` is gripped now: the truth monitors it from here to the release.
    fn start_grip(&mut self, i: usize) -> Result<(), IoError> {
        self.awaiting_grip = false;
        if matches!(self.arm.tool, Some(SimTool::ParallelJaw(_))) {
            self.world.set_grasped(i, true);
        }
        let now = self.world.time();
        let obj = self.world.object_pose(i).map_err(io)?;
        let rel = self.arm.tcp_pose(&self.world).inverse() * obj;
        let (o, w) = (rel.translation.vector * 1e3, obj.translation.vector);
        self.grip_offset = Some(([o.x, o.y, o.z], [w.x, w.y, w.z]));
        self.gripped_at = Some(now);
        // A slip, when injected, happens somewhere in the lift and transfer.
        self.pending_slip = self.faults.slip(SLIP_WINDOW).map(|e| (now + e.at, e));
        self.monitor = Some(
            GraspMonitor::start(&self.world, &self.arm, i, self.settings.grasp.clone())
                .map_err(io)?,
        );
        Ok(())
    }

    fn hold_still(&mut self, duration: f64) -> Result<(), IoError> {
        let dt = self.dt();
        let (q, _) = self.arm.read(&self.world);
        let q_cmd = self.last_command.clone().unwrap_or(q);
        let zero = vec![0.0; q_cmd.len()];
        let ticks = (duration / dt).ceil() as usize;
        for _ in 0..ticks {
            self.tick(&q_cmd, &zero, dt)?;
        }
        Ok(())
    }

    /// Time to close or open: `grip_time`, or longer when the fingers need it to travel their
    /// full stroke (half the opening each, at the finger speed) plus 0.15 s to squeeze.
    fn grip_duration(&self) -> f64 {
        let stroke = match &self.arm.tool {
            Some(SimTool::ParallelJaw(g)) => 0.5 * g.spec.max_opening / g.spec.speed + 0.15,
            _ => 0.0,
        };
        self.settings.grip_time.max(stroke)
    }

    fn dt(&self) -> f64 {
        1.0 / self.cell.config.motion.controller_rate_hz
    }

    /// The gripper's own sensor.
    fn sensor(&self) -> GripSensor {
        let holding = match &self.arm.tool {
            Some(SimTool::ParallelJaw(g)) => {
                let opening = g.opening(&self.world);
                opening > self.settings.min_grip_opening
                    && opening < g.spec.max_opening - self.settings.min_grip_travel
            }
            Some(SimTool::Suction(s)) => s.held_object().is_some(),
            None => false,
        };
        if holding {
            GripSensor::Holding
        } else {
            GripSensor::Empty
        }
    }
}

impl CellIo for SimCell<'_> {
    fn time(&self) -> f64 {
        self.world.time()
    }

    fn read_joints(&mut self) -> Result<Vec<f64>, IoError> {
        let (q, _) = self.arm.read(&self.world);
        Ok(self.faults.read_encoders(&q))
    }

    fn perceive(&mut self, review_attempt: u32) -> Result<Perception, IoError> {
        let positions = (0..self.world.object_count())
            .map(|i| {
                let p = self.world.object_pose(i).ok()?.translation.vector;
                Some([p.x, p.y, p.z])
            })
            .collect();
        let cap = self
            .camera
            .capture(&self.world, Some(&self.arm), &mut self.rng)
            .map_err(io)?;
        let q_reading = self.read_joints()?;
        let mut p = to_perception(self.cell, &cap, Some(&q_reading), review_attempt).map_err(io)?;
        self.perceived = Perceived {
            detections: p.truth.iter().map(|t| t.object).collect(),
            positions,
        };
        self.faults
            .corrupt_perception(&mut p.input, Some(&mut p.depth));
        if let Some(dir) = &self.settings.dump_perception {
            self.perception_calls += 1;
            dump_perception(dir, self.settings.seed, self.perception_calls, &mut p)?;
        }
        Ok(Perception {
            input: p.input,
            depth: Some((p.depth, p.depth_camera)),
        })
    }

    fn execute(
        &mut self,
        trajectory: &Trajectory,
        range: Range<usize>,
    ) -> Result<Execution, IoError> {
        let dt = trajectory.dt;
        let before = self.max_tracking_error;
        self.max_tracking_error = 0.0;
        let mut lost = false;
        let holding = self.sensor() == GripSensor::Holding && self.grip_time.is_some();
        for k in range {
            if k >= trajectory.len() {
                break;
            }
            self.tick(trajectory.q_at(k), trajectory.qdot_at(k), dt)?;
            if holding && !lost && self.sensor() == GripSensor::Empty {
                lost = true;
            }
        }
        let e = Execution {
            max_tracking_error: self.max_tracking_error,
            lost_grip: lost,
        };
        self.max_tracking_error = self.max_tracking_error.max(before);
        Ok(e)
    }

    fn grip(&mut self) -> Result<GripSensor, IoError> {
        let world = &mut self.world;
        match &mut self.arm.tool {
            Some(SimTool::ParallelJaw(g)) => {
                g.close(world);
                // A squeezed object creeps out of the pads unless friction converges (see
                // `WorldSettings::grasp_pgs_iterations`).
                world.set_grasp_pgs(true);
            }
            Some(SimTool::Suction(s)) => {
                let check = s.activate(world);
                self.miss_reason = check.reason.map(|r| format!("no seal: {r}"));
            }
            None => {
                return Err(IoError {
                    device: "gripper",
                    message: "no tool attached".into(),
                })
            }
        }
        self.hold_still(self.grip_duration())?;
        let held = self
            .arm
            .tool
            .as_ref()
            .and_then(|t| t.held_object(&self.world));
        self.grip_time = Some(self.world.time());
        self.perceived_at_grip = self.perceived.clone();
        match held {
            Some(i) => self.start_grip(i)?,
            // The jaw's drive stops when one finger meets an object; one pushed along by that
            // finger reaches the other a moment later, and is then as gripped as any (the
            // truth judges it from then on). A cup seals at once or not at all.
            None => {
                self.monitor = None;
                self.awaiting_grip = matches!(self.arm.tool, Some(SimTool::ParallelJaw(_)));
            }
        }
        Ok(self.sensor())
    }

    fn hold(&mut self, duration: f64) -> Result<GripSensor, IoError> {
        // The grasp check counts the hold from the grip: dwell at least until it is complete.
        let since = self
            .gripped_at
            .or(self.grip_time)
            .map_or(0.0, |t| self.world.time() - t);
        let wait = duration.max(self.settings.grasp.hold_time - since);
        self.hold_still(wait)?;
        Ok(self.sensor())
    }

    fn release(&mut self) -> Result<(), IoError> {
        let held_for = self
            .gripped_at
            .or(self.grip_time)
            .map_or(0.0, |t| self.world.time() - t);
        let gripped_late_s = match (self.gripped_at, self.grip_time) {
            (Some(a), Some(g)) => Some(a - g),
            _ => None,
        };
        self.awaiting_grip = false;
        let monitor = self.monitor.take();
        // Truth before opening: is the gripped object still in the fingers (or on the cup)?
        let in_tool = self
            .arm
            .tool
            .as_ref()
            .and_then(|t| t.held_object(&self.world));
        let world = &mut self.world;
        match &mut self.arm.tool {
            Some(SimTool::ParallelJaw(g)) => {
                g.open(world);
                world.set_grasp_pgs(false);
            }
            Some(SimTool::Suction(s)) => s.release(world),
            None => {}
        }
        self.pending_slip = None;
        if let Some(force) = self.restore_force.take() {
            if let Some(g) = self.arm.tool.as_mut().and_then(|t| t.parallel_jaw()) {
                g.set_max_force(&mut self.world, force).map_err(io)?;
            }
        }
        let mut truth = AttemptTruth {
            attempt: self.attempt,
            object: None,
            success: false,
            cause: "missed".into(),
            slipped: false,
            detail: String::new(),
            max_slip_mm: None,
            max_turn_deg: None,
            held_for,
            gripped_late_s,
            tcp_T_object_mm: self.grip_offset.map(|(o, _)| o),
            object_at_grip: self.grip_offset.map(|(_, p)| p),
            target: None,
            target_at_perception: None,
            estimate_error_mm: None,
            moved_before_grip_mm: None,
            perceived: std::mem::take(&mut self.perceived_at_grip),
            controller_outcome: String::new(),
            grasp: String::new(),
            unexplained_depth_points: 0,
            variant: String::new(),
            cycle_time: 0.0,
            compute_time: 0.0,
        };
        if monitor.is_none() {
            truth.detail = self
                .miss_reason
                .take()
                .unwrap_or_else(|| "nothing between the fingers when they closed".into());
        }
        if let Some(m) = monitor {
            self.world.set_grasped(m.object, false);
            let r = m.finish(&self.world);
            truth.object = Some(m.object);
            truth.max_slip_mm = Some(r.max_slip * 1e3);
            truth.max_turn_deg = Some(r.max_slip_angle.to_degrees());
            let inside = self.world.object_inside_bin(m.object).unwrap_or(true);
            let held = in_tool == Some(m.object);
            truth.success = held && held_for + 1e-9 >= self.settings.grasp.hold_time && !inside;
            // The monitor's slip limits are stricter than "still held": an object that turned
            // or slid in the fingers but reached the place pose counts as placed, with the slip
            // reported.
            if let crate::sim::GraspOutcome::Dropped { reason, at_time } = &r.outcome {
                truth.slipped = true;
                truth.detail = format!("{reason} at t = {at_time:.3} s");
            }
            truth.cause = if truth.success {
                "placed".into()
            } else if !held {
                "dropped".into()
            } else if inside {
                "released_in_bin".into()
            } else {
                "hold_too_short".into()
            };
            if truth.success {
                // Into the output tray (not simulated): the object leaves the cell.
                self.world.remove_object(m.object).map_err(io)?;
            }
        }
        self.hold_still(self.grip_duration())?;
        self.grip_time = None;
        self.gripped_at = None;
        self.grip_offset = None;
        let success = truth.success;
        self.truths.push(truth);
        self.attempt += 1;
        (self.progress)(PickProgress {
            attempts: self.truths.len(),
            placed: self.truths.iter().filter(|t| t.success).count(),
            success,
            sim_time: self.world.time() - self.sim_t0,
        });
        Ok(())
    }
}

/// Runs one episode of `cell` (planning with `believed`, the cell as the controller knows it:
/// the same cell, or one with a hand-eye error injected).
pub fn run_episode(cell: &Cell, settings: &EpisodeSettings) -> Result<EpisodeReport, SimError> {
    run_episode_with_progress(cell, settings, &mut |_| {})
}

/// [`run_episode`], telling `progress` as each pick attempt ends (after the release).
pub fn run_episode_with_progress(
    cell: &Cell,
    settings: &EpisodeSettings,
    progress: &mut dyn FnMut(PickProgress),
) -> Result<EpisodeReport, SimError> {
    let wall = Instant::now();
    let mut faults = FaultInjector::new(settings.faults.clone(), settings.seed)?;
    let camera = sim_camera(cell, &settings.sensor)?;
    // The sensor's depth resolution may differ from the configured one; plan with its pixel map.
    let true_cell = cell_for_sensor(cell, &camera);
    let believed = faults.believed_cell(&true_cell);
    let mut world = world_for_cell(cell, settings.world.clone())?;
    let spec = object_spec(cell, &ObjectPhysics::for_model(&cell.config.object))?;
    world.drop_objects(&[(spec, settings.objects)], &settings.drop)?;
    let view_q = cell
        .view_configurations
        .first()
        .cloned()
        .ok_or_else(|| SimError::Invalid {
            what: "cell".into(),
            problems: vec!["the cell has no view pose".into()],
        })?;
    let arm_settings = ArmSettings {
        kind: settings.arm,
        ..ArmSettings::default()
    };
    let mut arm = arm_for_cell(&mut world, cell, &view_q, &arm_settings)?;
    arm.attach_tool(&mut world, &tool_spec(cell))?;
    faults.apply_torque_saturation(&mut arm)?;
    let sim_t0 = world.time();
    let setup_wall_time = wall.elapsed().as_secs_f64();
    let wall = Instant::now();
    let objects_at_start = world.active_objects().len();

    let plan = plan_settings(&believed).map_err(|e| SimError::Invalid {
        what: "cell motion settings".into(),
        problems: vec![e.to_string()],
    })?;
    let scene = collision_scene(&believed).map_err(|e| SimError::Invalid {
        what: "cell collision scene".into(),
        problems: vec![e.to_string()],
    })?;
    let mut place_q = view_q.clone();
    let lim = &cell.robot.limits[0];
    place_q[0] = if lim.contains(view_q[0] + settings.place_turn) {
        view_q[0] + settings.place_turn
    } else {
        view_q[0] - settings.place_turn
    };
    let mut ctrl = ControllerSettings::new(place_q, 1.0 / cell.config.motion.controller_rate_hz);
    ctrl.max_attempts = if settings.max_attempts > 0 {
        settings.max_attempts
    } else {
        (3 * settings.objects as u32).max(3)
    };
    ctrl.max_time = if settings.max_time > 0.0 {
        settings.max_time
    } else {
        60.0 * settings.objects.max(1) as f64
    };

    let mut io = SimCell {
        world,
        arm,
        camera,
        cell: &true_cell,
        settings,
        rng: ChaCha8Rng::seed_from_u64(settings.seed ^ 0x5eed_ca3e),
        faults,
        monitor: None,
        grip_time: None,
        gripped_at: None,
        awaiting_grip: false,
        truths: Vec::new(),
        in_contact: Vec::new(),
        collisions: Vec::new(),
        max_tracking_error: 0.0,
        last_command: None,
        pending_slip: None,
        restore_force: None,
        grip_offset: None,
        perceived: Perceived::default(),
        perceived_at_grip: Perceived::default(),
        miss_reason: None,
        perception_calls: 0,
        attempt: 0,
        sim_t0,
        progress,
    };
    // Power-up: the motors take the view configuration before the controller starts (the
    // multibody's link poses only follow its joints once the world has stepped).
    io.hold_still(STARTUP_TIME).map_err(|e| SimError::Invalid {
        what: "start-up".into(),
        problems: vec![e.to_string()],
    })?;
    let run: RunReport = run_controller(&believed, &scene, &plan, &ctrl, &mut io).map_err(|e| {
        SimError::Invalid {
            what: "controller".into(),
            problems: vec![e.to_string()],
        }
    })?;
    Ok(report(
        cell,
        settings,
        objects_at_start,
        sim_t0,
        (wall, setup_wall_time),
        run,
        io,
    ))
}

fn report(
    cell: &Cell,
    settings: &EpisodeSettings,
    objects: usize,
    sim_t0: f64,
    (wall, setup_wall_time): (Instant, f64),
    run: RunReport,
    io: SimCell,
) -> EpisodeReport {
    let mut truths = io.truths;
    for (t, a) in truths.iter_mut().zip(&run.attempts) {
        t.controller_outcome = a.outcome.cause().into();
        t.grasp = a.grasp.clone();
        t.unexplained_depth_points = a.unexplained_depth_points;
        t.variant = a.variant.into();
        t.cycle_time = a.end_time - a.start_time;
        t.compute_time = a.compute_time;
        let at_perception = |o: usize| t.perceived.positions.get(o).copied().flatten();
        t.target = usize::try_from(a.object_id)
            .ok()
            .and_then(|id| t.perceived.detections.get(id).copied());
        t.target_at_perception = t.target.and_then(at_perception);
        if let Some(p) = t.target_at_perception {
            let est = cell.world_T_base
                * nalgebra::Point3::from(nalgebra::Vector3::from(a.object_position));
            t.estimate_error_mm = Some((est.coords - nalgebra::Vector3::from(p)).norm() * 1e3);
        }
        if let (Some(g), Some(p)) = (t.object_at_grip, t.object.and_then(at_perception)) {
            t.moved_before_grip_mm =
                Some((nalgebra::Vector3::from(g) - nalgebra::Vector3::from(p)).norm() * 1e3);
        }
    }
    // Attempts the controller made but the cell never released (a fault mid-pick).
    for a in run.attempts.iter().skip(truths.len()) {
        truths.push(AttemptTruth {
            attempt: a.index,
            object: None,
            success: false,
            slipped: false,
            cause: match &a.outcome {
                PickOutcome::Fault { .. } => "fault".into(),
                o => o.cause().into(),
            },
            detail: match &a.outcome {
                PickOutcome::Fault { detail } => detail.clone(),
                _ => String::new(),
            },
            max_slip_mm: None,
            max_turn_deg: None,
            held_for: 0.0,
            gripped_late_s: None,
            tcp_T_object_mm: None,
            object_at_grip: None,
            target: None,
            target_at_perception: None,
            estimate_error_mm: None,
            moved_before_grip_mm: None,
            perceived: Perceived::default(),
            controller_outcome: a.outcome.cause().into(),
            grasp: a.grasp.clone(),
            unexplained_depth_points: a.unexplained_depth_points,
            variant: a.variant.into(),
            cycle_time: a.end_time - a.start_time,
            compute_time: a.compute_time,
        });
    }
    let successes = truths.iter().filter(|t| t.success).count();
    let mut failures_by_cause = BTreeMap::new();
    for t in truths.iter().filter(|t| !t.success) {
        *failures_by_cause.entry(t.cause.clone()).or_insert(0) += 1;
    }
    let attempts = truths.len();
    let sim_time = io.world.time() - sim_t0;
    let wall_time = wall.elapsed().as_secs_f64();
    let stats = io.arm.stats();
    EpisodeReport {
        cell: cell.config.name.clone(),
        seed: settings.seed,
        objects,
        placed: successes,
        remaining_in_bin: io
            .world
            .active_objects()
            .into_iter()
            .filter(|&i| io.world.object_inside_bin(i).unwrap_or(false))
            .count(),
        attempts,
        successes,
        success_rate: (attempts > 0).then(|| successes as f64 / attempts as f64),
        failures_by_cause,
        slipped: truths.iter().filter(|t| t.slipped).count(),
        reviews: run.reviews,
        nudges: run.nudges,
        perception_failures: run.perception_failures,
        collisions: io.collisions.len(),
        collision_events: io.collisions,
        limit_violations: stats.limit_violations,
        first_limit_violation: stats.first_limit_violation.clone(),
        mean_cycle_time: (successes > 0).then(|| sim_time / successes as f64),
        compute_time_per_pick: (attempts > 0).then(|| run.compute_time / attempts as f64),
        sim_time,
        wall_time,
        setup_wall_time,
        real_time_factor: if wall_time > 0.0 {
            sim_time / wall_time
        } else {
            0.0
        },
        max_joint_tracking_error: stats.max_error(),
        stop: run.stop,
        faults: io.faults.stats().clone(),
        attempts_detail: truths,
        events: run.events,
    }
}

/// The totals over the episodes of a run (`report.json`'s `total`). Ratios without a
/// denominator (no attempt, no success, no episode) are None (JSON null), not 0.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SimTotal {
    pub episodes: usize,
    /// Episodes that made no attempt: they have no success rate and are left out of
    /// `mean_episode_success_rate`.
    pub episodes_without_attempts: usize,
    pub objects: usize,
    pub placed: usize,
    pub remaining_in_bin: usize,
    pub attempts: usize,
    pub successes: usize,
    /// Successes over attempts, all episodes pooled.
    pub success_rate: Option<f64>,
    /// The mean of the episodes' success rates over the episodes with attempts (the dashed
    /// line of `report.svg`).
    pub mean_episode_success_rate: Option<f64>,
    pub failures_by_cause: BTreeMap<String, usize>,
    pub slipped: usize,
    pub reviews: u64,
    pub nudges: u64,
    pub perception_failures: u64,
    pub collisions: usize,
    pub limit_violations: u64,
    /// Simulated seconds per successful pick.
    pub mean_cycle_time: Option<f64>,
    /// Wall seconds of perception and planning per attempt.
    pub compute_time_per_pick: Option<f64>,
    pub sim_time: f64,
    /// Per core: simulated seconds over the wall seconds of the episodes that simulated them.
    pub real_time_factor: Option<f64>,
    /// Wall seconds of the whole run.
    pub wall_time: f64,
    /// Building the worlds and settling the objects, outside the real-time factor (s).
    pub setup_wall_time: f64,
    /// How many episodes stopped for each reason.
    pub stops: BTreeMap<String, usize>,
}

impl SimTotal {
    /// The totals of `reports`, run in `wall_time` seconds.
    pub fn of(reports: &[EpisodeReport], wall_time: f64) -> SimTotal {
        // Summed from +0.0: an empty f64 sum is −0.0.
        let sum = |f: &dyn Fn(&EpisodeReport) -> f64| reports.iter().fold(0.0, |a, r| a + f(r));
        let count = |f: &dyn Fn(&EpisodeReport) -> usize| reports.iter().map(f).sum::<usize>();
        let attempts = count(&|r| r.attempts);
        let successes = count(&|r| r.successes);
        let sim_time = sum(&|r| r.sim_time);
        let episode_wall = sum(&|r| r.wall_time);
        let compute = sum(&|r| r.compute_time_per_pick.unwrap_or(0.0) * r.attempts as f64);
        let rates: Vec<f64> = reports.iter().filter_map(|r| r.success_rate).collect();
        let mut failures_by_cause: BTreeMap<String, usize> = BTreeMap::new();
        let mut stops: BTreeMap<String, usize> = BTreeMap::new();
        for r in reports {
            for (k, v) in &r.failures_by_cause {
                *failures_by_cause.entry(k.clone()).or_insert(0) += v;
            }
            *stops.entry(r.stop.reason().to_string()).or_insert(0) += 1;
        }
        SimTotal {
            episodes: reports.len(),
            episodes_without_attempts: reports.len() - rates.len(),
            objects: count(&|r| r.objects),
            placed: count(&|r| r.placed),
            remaining_in_bin: count(&|r| r.remaining_in_bin),
            attempts,
            successes,
            success_rate: (attempts > 0).then(|| successes as f64 / attempts as f64),
            mean_episode_success_rate: (!rates.is_empty())
                .then(|| rates.iter().sum::<f64>() / rates.len() as f64),
            failures_by_cause,
            slipped: count(&|r| r.slipped),
            reviews: reports.iter().map(|r| u64::from(r.reviews)).sum(),
            nudges: reports.iter().map(|r| u64::from(r.nudges)).sum(),
            perception_failures: reports
                .iter()
                .map(|r| u64::from(r.perception_failures))
                .sum(),
            collisions: count(&|r| r.collisions),
            limit_violations: reports.iter().map(|r| r.limit_violations).sum(),
            mean_cycle_time: (successes > 0).then(|| sim_time / successes as f64),
            compute_time_per_pick: (attempts > 0).then(|| compute / attempts as f64),
            sim_time,
            real_time_factor: (episode_wall > 0.0).then(|| sim_time / episode_wall),
            wall_time,
            setup_wall_time: sum(&|r| r.setup_wall_time),
            stops,
        }
    }
}

/// Every problem with the settings that would stop an episode before it starts.
pub fn check_episode_settings(cell: &Cell, settings: &EpisodeSettings) -> Result<(), SimError> {
    let mut p = Vec::new();
    if let Err(e) = sim_camera(cell, &settings.sensor) {
        p.push(e.to_string());
    }
    if let Err(e) = FaultInjector::new(settings.faults.clone(), settings.seed) {
        p.push(format!("faults: {e}"));
    }
    for (n, v) in [
        ("grip_time", settings.grip_time),
        ("min_grip_opening", settings.min_grip_opening),
        ("min_grip_travel", settings.min_grip_travel),
        ("collision_depth", settings.collision_depth),
        ("grasp.hold_time", settings.grasp.hold_time),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            p.push(format!("{n} must be a finite number >= 0, got {v}"));
        }
    }
    if settings.objects == 0 {
        p.push("objects must be >= 1".into());
    }
    p.extend(
        settings
            .drop
            .problems()
            .into_iter()
            .map(|e| format!("drop.{e}")),
    );
    if cell.view_configurations.is_empty() {
        p.push("the cell has no view pose".into());
    }
    if p.is_empty() {
        Ok(())
    } else {
        Err(SimError::Invalid {
            what: "episode settings".into(),
            problems: p,
        })
    }
}

fn dump_perception(
    dir: &std::path::Path,
    seed: u64,
    n: u32,
    p: &mut super::perceive::SimPerception,
) -> Result<(), IoError> {
    let fail = |e: String| IoError {
        device: "perception dump",
        message: e,
    };
    std::fs::create_dir_all(dir).map_err(|e| fail(format!("{}: {e}", dir.display())))?;
    let stem = format!("perception_{seed}_{n:03}");
    let depth_name = format!("{stem}_depth.f32");
    let bytes: Vec<u8> = p.depth.data.iter().flat_map(|z| z.to_le_bytes()).collect();
    std::fs::write(dir.join(&depth_name), bytes).map_err(|e| fail(e.to_string()))?;
    let mut input = p.input.clone();
    let c = p.depth_camera;
    input.depth = Some(crate::perception::input::DepthSpec {
        path: depth_name,
        format: crate::perception::DepthFormat::F32M,
        width: Some(c.width),
        height: Some(c.height),
        intrinsics: Some(crate::perception::Intrinsics {
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
        }),
    });
    let text = serde_json::to_string_pretty(&input).map_err(|e| fail(e.to_string()))?;
    std::fs::write(dir.join(format!("{stem}.json")), text).map_err(|e| fail(e.to_string()))
}
