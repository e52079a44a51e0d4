//! The pick controller: View → Perceive → (Re-view, at most the cell's `review.max_attempts`)
//! → Select → Plan → Execute → Close → Lift → Place → View, against any [`CellIo`] (the
//! simulated cell in `sim`, or real hardware behind the same trait).
//!
//! The controller only knows what a real one would: encoder readings, the detector's output and
//! the gripper's sensor. Everything it commands was planned by [`plan_pick`] or
//! [`plan_joint_move`] and checked for joint limits and collisions with the bin first, so a
//! fault in perception can make a pick fail but cannot make the arm leave its limits or drive
//! into the bin. A failed grasp (the gripper sensor says nothing is held) is retried up to
//! `max_retries_per_object` times, with the object's location avoided for `avoid_for_attempts`
//! attempts in between (or until only avoided objects are in view). A view with nothing
//! detected or nothing feasible moves on to the next of the cell's view poses; when nothing
//! plans and an object lies near a wall, it is nudged away from it ([`plan_nudge`]).

use super::pick::{plan_nudge, plan_pick, NudgeSettings, PickMotion};
use super::scene::{check_motion, check_motion_holding, held_object, CellScene, HeldObject};
use super::{Cell, CellError};
use crate::perception::{estimate_grasps, Capture, DepthImage, PerceptionInput, PinholeCamera};
use crate::trajectory::{plan_joint_move, JointMoveSettings, Phase, PlanSettings, Trajectory};
use nalgebra::Vector3;
use std::collections::BTreeMap;
use std::ops::Range;
use std::time::Instant;

/// A failure of the cell's input/output (a device fault, or the simulator reporting one).
#[derive(Debug, Clone, thiserror::Error)]
#[error("{device}: {message}")]
pub struct IoError {
    pub device: &'static str,
    pub message: String,
}

#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    #[error("invalid controller settings: {}", .0.join("; "))]
    Settings(Vec<String>),
    #[error(transparent)]
    Cell(#[from] CellError),
}

/// One capture as the detector delivered it.
#[derive(Debug, Clone)]
pub struct Perception {
    pub input: PerceptionInput,
    pub depth: Option<(DepthImage, PinholeCamera)>,
}

/// What streaming a trajectory did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Execution {
    /// Largest joint tracking error seen (rad or m).
    pub max_tracking_error: f64,
    /// The gripper sensor lost the object during this motion (when one was held).
    pub lost_grip: bool,
}

/// The gripper's own sensor after closing: finger travel for a parallel jaw, vacuum for suction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GripSensor {
    Holding,
    Empty,
}

/// The cell as the controller sees it.
pub trait CellIo {
    /// Controller clock (s).
    fn time(&self) -> f64;
    /// Joint encoder reading (rad or m).
    fn read_joints(&mut self) -> Result<Vec<f64>, IoError>;
    /// One capture at the current pose; `review_attempt` is passed on to perception.
    fn perceive(&mut self, review_attempt: u32) -> Result<Perception, IoError>;
    /// Streams samples `range` of `trajectory` at its rate.
    fn execute(
        &mut self,
        trajectory: &Trajectory,
        range: Range<usize>,
    ) -> Result<Execution, IoError>;
    /// Closes the gripper (or switches the vacuum on) at the current pose and waits for it.
    fn grip(&mut self) -> Result<GripSensor, IoError>;
    /// Holds the current pose for `duration` s; returns whether the gripper still holds.
    fn hold(&mut self, duration: f64) -> Result<GripSensor, IoError>;
    /// Opens the gripper (or vents) and waits for it.
    fn release(&mut self) -> Result<(), IoError>;
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ControllerSettings {
    /// Grasp attempts in one run.
    pub max_attempts: u32,
    /// Controller time budget (s).
    pub max_time: f64,
    /// Retries of an object whose grasp failed, before it is skipped for good.
    pub max_retries_per_object: u32,
    /// Attempts during which a failed object's location is avoided.
    pub avoid_for_attempts: u32,
    /// Two candidates within this distance are the same object (m).
    pub avoid_radius: f64,
    /// Views in a row that see nothing before the bin counts as empty (at least one per view
    /// pose: each such view moves on to the cell's next view pose).
    pub empty_views_to_stop: u32,
    /// Views in a row with objects but no feasible grasp before giving up (at least one per
    /// view pose, as above).
    pub infeasible_views_to_stop: u32,
    /// Perception failures (errors, garbage) in a row before stopping.
    pub perception_failures_to_stop: u32,
    /// Time the object is held at the place pose before release; with the transfer it makes up
    /// the hold of the grasp check (s).
    pub hold_at_place: f64,
    /// Joint configuration of the place pose (above the output tray).
    pub place_q: Vec<f64>,
    /// Transfer moves to the place pose and back.
    pub transfer: JointMoveSettings,
    /// When no grasp of what is in view plans, nudge an object near a wall away from it (see
    /// [`plan_nudge`]); `None` never nudges.
    pub nudge: Option<NudgeSettings>,
    /// Nudges in a row without a grasp attempt before an infeasible view counts as such.
    pub max_nudges_in_a_row: u32,
}

impl ControllerSettings {
    /// Defaults for a cell, with the place configuration given.
    pub fn new(place_q: Vec<f64>, controller_dt: f64) -> ControllerSettings {
        ControllerSettings {
            max_attempts: 100,
            max_time: 3600.0,
            max_retries_per_object: 2,
            avoid_for_attempts: 2,
            avoid_radius: 0.03,
            empty_views_to_stop: 3,
            infeasible_views_to_stop: 3,
            perception_failures_to_stop: 5,
            hold_at_place: 0.5,
            place_q,
            transfer: JointMoveSettings {
                dt: controller_dt,
                ..JointMoveSettings::default()
            },
            nudge: Some(NudgeSettings::default()),
            max_nudges_in_a_row: 2,
        }
    }

    pub fn problems(&self, dof: usize) -> Vec<String> {
        let mut p = Vec::new();
        if self.max_attempts == 0 {
            p.push("max_attempts must be >= 1".into());
        }
        for (n, v) in [
            ("max_time", self.max_time),
            ("avoid_radius", self.avoid_radius),
            ("hold_at_place", self.hold_at_place),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                p.push(format!("{n} must be a finite number >= 0, got {v}"));
            }
        }
        for (n, v) in [
            ("empty_views_to_stop", self.empty_views_to_stop),
            ("infeasible_views_to_stop", self.infeasible_views_to_stop),
            (
                "perception_failures_to_stop",
                self.perception_failures_to_stop,
            ),
        ] {
            if v == 0 {
                p.push(format!("{n} must be >= 1"));
            }
        }
        if self.place_q.len() != dof {
            p.push(format!(
                "place_q has {} values, the robot has {dof} joints",
                self.place_q.len()
            ));
        }
        if let Err(e) = self.transfer.validate() {
            p.push(format!("transfer: {e}"));
        }
        if let Some(n) = &self.nudge {
            p.extend(n.problems());
        }
        p
    }
}

/// Why the run ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum StopReason {
    /// Perception saw no object on `empty_views_to_stop` views in a row.
    BinEmpty,
    /// Objects were seen but none could be grasped (or all are skipped after failed retries).
    NoFeasibleGrasp {
        detail: Infeasible,
    },
    AttemptBudget,
    TimeBudget,
    /// Perception failed `perception_failures_to_stop` times in a row.
    PerceptionFailing {
        detail: String,
    },
    /// The cell reported a fault; the controller stopped where it was.
    Fault {
        detail: String,
    },
}

impl StopReason {
    /// The JSON tag (`"reason"`) of this stop.
    pub fn reason(&self) -> &'static str {
        match self {
            StopReason::BinEmpty => "bin_empty",
            StopReason::NoFeasibleGrasp { .. } => "no_feasible_grasp",
            StopReason::AttemptBudget => "attempt_budget",
            StopReason::TimeBudget => "time_budget",
            StopReason::PerceptionFailing { .. } => "perception_failing",
            StopReason::Fault { .. } => "fault",
        }
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PickOutcome {
    /// Held through the transfer and the hold, released at the place pose.
    Placed,
    /// The gripper closed on nothing.
    Missed,
    /// The gripper sensor lost the object during the lift, the transfer or the hold.
    Dropped { during: String },
    /// The cell failed during the attempt.
    Fault { detail: String },
}

impl PickOutcome {
    pub fn cause(&self) -> &'static str {
        match self {
            PickOutcome::Placed => "placed",
            PickOutcome::Missed => "missed",
            PickOutcome::Dropped { .. } => "dropped",
            PickOutcome::Fault { .. } => "fault",
        }
    }
}

/// One grasp attempt as the controller saw it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Attempt {
    pub index: u32,
    pub object_id: u64,
    pub grasp: String,
    pub variant: &'static str,
    /// Estimated object position, base frame (m).
    pub object_position: [f64; 3],
    pub start_time: f64,
    pub end_time: f64,
    /// Re-views made before this attempt.
    pub reviews: u32,
    pub outcome: PickOutcome,
    /// Wall time spent in perception and planning for this attempt (s).
    pub compute_time: f64,
    pub max_tracking_error: f64,
    /// Depth points no model explains inside the open tool along the chosen final approach (0
    /// unless nothing without them planned; see `PickMotion::Grasp`).
    pub unexplained_depth_points: usize,
}

/// Why nothing could be grasped from a view.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Infeasible {
    /// Every detected object lies where a grasp failed before.
    AllAvoided { avoided: usize },
    /// Grasp options were planned and none passed: how many, and the first few distinct
    /// reasons (at most 4).
    OptionsTried {
        tried: usize,
        reasons: Vec<TriedReason>,
    },
    /// Perception offered no candidate: the first few rejections (at most 3).
    NoCandidate {
        rejected: Vec<crate::perception::Rejection>,
    },
}

/// One grasp option that did not plan.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TriedReason {
    pub grasp: String,
    pub reason: String,
}

/// A state change, for the episode log.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Event {
    /// Cell time (s).
    pub time: f64,
    #[serde(flatten)]
    pub kind: EventKind,
}

/// What happened, with its data in named fields (JSON: `"event"` names the variant).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum EventKind {
    /// Moving to a view pose.
    View,
    /// The direct move to the view pose would collide: back along the re-view arcs first.
    ViewUnwind {
        collision: String,
        arcs: usize,
    },
    Perceive {
        review_attempt: u32,
    },
    PerceptionFailed {
        error: String,
    },
    NothingDetected,
    /// The perception layer rejected the input.
    PerceptionRejected {
        reason: String,
    },
    /// Only avoided objects were left to try (`besides_none`: nothing else was detected; else
    /// nothing else planned): their avoidance ends now.
    RetryAvoided {
        avoided: usize,
        besides_none: bool,
    },
    /// Every detected object is avoided.
    AllAvoided {
        avoided: usize,
    },
    /// The planner rejected the perception input.
    PlanRejectedInput {
        error: String,
    },
    /// Flying a re-view arc.
    Review {
        review_attempt: u32,
    },
    /// The re-view cannot be flown: planning without it.
    ReviewInfeasible {
        reason: String,
    },
    NothingFeasible {
        why: Infeasible,
    },
    /// Streaming the approach to the grasp.
    Approach {
        samples: usize,
    },
    Close,
    /// Lifting; the gripper sensor after closing.
    Lift {
        gripper: GripSensor,
    },
    Place,
    /// An attempt ended.
    Pick {
        attempt: u32,
        outcome: PickOutcome,
    },
    /// No nudge planned.
    NoNudge {
        reasons: Vec<String>,
    },
    /// Pressing on an object and dragging it `drag` (m) along `direction` (base frame) away
    /// from a wall or a neighbour.
    Nudge {
        object_id: u64,
        drag: f64,
        direction: [f64; 3],
        away_from: &'static str,
    },
    /// The run ended.
    Done {
        stop: StopReason,
    },
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunReport {
    pub attempts: Vec<Attempt>,
    pub reviews: u32,
    /// Objects nudged away from a wall because no grasp planned.
    pub nudges: u32,
    pub perception_failures: u32,
    /// Views with objects where no candidate planned.
    pub infeasible_views: u32,
    pub stop: StopReason,
    /// Wall time in perception + planning over the run (s).
    pub compute_time: f64,
    pub events: Vec<Event>,
}

impl RunReport {
    pub fn placed(&self) -> usize {
        self.attempts
            .iter()
            .filter(|a| a.outcome == PickOutcome::Placed)
            .count()
    }

    pub fn failures_by_cause(&self) -> BTreeMap<String, usize> {
        let mut m = BTreeMap::new();
        for a in &self.attempts {
            if a.outcome != PickOutcome::Placed {
                *m.entry(a.outcome.cause().to_string()).or_insert(0) += 1;
            }
        }
        m
    }
}

/// How far outside a joint limit an encoder reading may be and still start a plan (rad or m).
pub const ENCODER_LIMIT_SLACK: f64 = 1e-3;

struct Avoided {
    position: [f64; 3],
    failures: u32,
    until_attempt: u32,
}

struct Run<'a, Io: CellIo> {
    cell: &'a Cell,
    scene: &'a CellScene,
    plan: &'a PlanSettings,
    settings: &'a ControllerSettings,
    io: &'a mut Io,
    report: RunReport,
    avoided: Vec<Avoided>,
    /// The re-view arcs flown since the arm left the view pose, each reversed: a collision-free
    /// way back when the direct joint move to the view is not.
    review_unwind: Vec<Trajectory>,
}

/// Runs the controller until the bin is empty, nothing is feasible, a budget is spent or the
/// cell faults. The arm must start at rest; the first move goes to the cell's first view pose.
pub fn run_controller<Io: CellIo>(
    cell: &Cell,
    scene: &CellScene,
    plan: &PlanSettings,
    settings: &ControllerSettings,
    io: &mut Io,
) -> Result<RunReport, ControllerError> {
    let problems = settings.problems(cell.robot.dof());
    if !problems.is_empty() {
        return Err(ControllerError::Settings(problems));
    }
    let mut run = Run {
        cell,
        scene,
        plan,
        settings,
        io,
        report: RunReport {
            attempts: Vec::new(),
            reviews: 0,
            nudges: 0,
            perception_failures: 0,
            infeasible_views: 0,
            stop: StopReason::AttemptBudget,
            compute_time: 0.0,
            events: Vec::new(),
        },
        avoided: Vec::new(),
        review_unwind: Vec::new(),
    };
    let stop = match run.main_loop() {
        Ok(s) => s,
        Err(Stop::Io(e)) => StopReason::Fault {
            detail: e.to_string(),
        },
        Err(Stop::Cell(e)) => return Err(ControllerError::Cell(e)),
    };
    run.event(EventKind::Done { stop: stop.clone() });
    run.report.stop = stop;
    Ok(run.report)
}

enum Stop {
    Io(IoError),
    Cell(CellError),
}

impl From<IoError> for Stop {
    fn from(e: IoError) -> Self {
        Stop::Io(e)
    }
}

impl From<CellError> for Stop {
    fn from(e: CellError) -> Self {
        Stop::Cell(e)
    }
}

/// Where the next step of the loop starts.
enum Next {
    View,
    /// Perceive again where the arm is (after a re-view arc).
    PerceiveHere(u32),
}

impl<Io: CellIo> Run<'_, Io> {
    fn event(&mut self, kind: EventKind) {
        let time = self.io.time();
        self.report.events.push(Event { time, kind });
    }

    /// The view pose `index` (modulo the cell's view poses).
    fn view_q(&self, index: usize) -> Result<Vec<f64>, Stop> {
        let views = &self.cell.view_configurations;
        views
            .get(index % views.len().max(1))
            .cloned()
            .ok_or_else(|| {
                Stop::Cell(CellError::Build {
                    cell: self.cell.config.name.clone(),
                    problems: vec!["view_poses: the cell has no view pose".into()],
                })
            })
    }

    /// The encoder reading as a planning start. Encoder noise can put a joint that rests at a
    /// limit a hair outside it; such a reading (within `ENCODER_LIMIT_SLACK`) starts the plan at
    /// the limit, anything further out is a fault.
    fn start_q(&mut self) -> Result<Vec<f64>, Stop> {
        let mut q = self.io.read_joints()?;
        for (i, v) in q.iter_mut().enumerate() {
            let lim = &self.cell.robot.limits[i];
            if *v < lim.lower && lim.lower - *v <= ENCODER_LIMIT_SLACK {
                *v = lim.lower;
            } else if *v > lim.upper && *v - lim.upper <= ENCODER_LIMIT_SLACK {
                *v = lim.upper;
            }
        }
        Ok(q)
    }

    /// A checked joint move from the current reading to `goal`, executed.
    fn joint_move(&mut self, goal: &[f64], phase: Phase) -> Result<Execution, Stop> {
        self.joint_move_holding(goal, phase, None)
    }

    /// [`Self::joint_move`], with the held object checked along it when there is one.
    fn joint_move_holding(
        &mut self,
        goal: &[f64],
        phase: Phase,
        held: Option<&HeldObject>,
    ) -> Result<Execution, Stop> {
        match self.checked_joint_move(goal, phase, held)? {
            Some(Ok(traj)) => Ok(self.io.execute(&traj, 0..traj.len())?),
            Some(Err(collision)) => Err(Stop::Io(IoError {
                device: "planner",
                message: format!(
                    "the joint move ({}) would collide: {collision}",
                    phase.name()
                ),
            })),
            None => Ok(Execution::default()),
        }
    }

    /// To the view pose `view_q`: the direct joint move, or, when that would collide after
    /// re-view arcs, back along the arcs first.
    fn move_to_view(&mut self, view_q: &[f64]) -> Result<(), Stop> {
        let unwind = std::mem::take(&mut self.review_unwind);
        let collision = match self.checked_joint_move(view_q, Phase::ToView, None)? {
            Some(Ok(traj)) => {
                self.io.execute(&traj, 0..traj.len())?;
                return Ok(());
            }
            None => return Ok(()),
            Some(Err(collision)) => collision,
        };
        if unwind.is_empty() {
            return Err(Stop::Io(IoError {
                device: "planner",
                message: format!("the joint move (to_view) would collide: {collision}"),
            }));
        }
        self.event(EventKind::ViewUnwind {
            collision: collision.clone(),
            arcs: unwind.len(),
        });
        for arc in unwind.iter().rev() {
            self.io.execute(arc, 0..arc.len())?;
        }
        self.joint_move(view_q, Phase::ToView)?;
        Ok(())
    }

    /// A joint move from the current reading to `goal`, planned and checked: `None` when
    /// already there, `Some(Err(why))` when it would collide.
    fn checked_joint_move(
        &mut self,
        goal: &[f64],
        phase: Phase,
        held: Option<&HeldObject>,
    ) -> Result<Option<Result<Trajectory, String>>, Stop> {
        let start = self.start_q()?;
        if start.iter().zip(goal).all(|(a, b)| (a - b).abs() < 1e-4) {
            return Ok(None);
        }
        let traj = plan_joint_move(
            &self.cell.robot,
            &start,
            goal,
            phase,
            &self.settings.transfer,
        )
        .map_err(|e| {
            Stop::Io(IoError {
                device: "planner",
                message: format!("joint move ({}): {e}", phase.name()),
            })
        })?;
        let check = match held {
            Some(h) => check_motion_holding(self.cell, self.scene, &traj, h)?,
            None => check_motion(self.cell, self.scene, &traj, None)?,
        };
        Ok(Some(if check.clear {
            Ok(traj)
        } else {
            Err(check.describe())
        }))
    }

    fn main_loop(&mut self) -> Result<StopReason, Stop> {
        // Views that showed nothing graspable move on to the cell's next view pose; stopping
        // takes at least one look from every view pose.
        let mut view_index = 0usize;
        self.view_q(0)?;
        let n_views = self.cell.view_configurations.len() as u32;
        let empty_to_stop = self.settings.empty_views_to_stop.max(n_views);
        let infeasible_to_stop = self.settings.infeasible_views_to_stop.max(n_views);
        let mut empty_views = 0u32;
        let mut infeasible_views = 0u32;
        let mut perception_failures = 0u32;
        let mut nudges_in_a_row = 0u32;
        let mut next = Next::View;
        loop {
            if self.report.attempts.len() as u32 >= self.settings.max_attempts {
                return Ok(StopReason::AttemptBudget);
            }
            if self.io.time() >= self.settings.max_time {
                return Ok(StopReason::TimeBudget);
            }
            let review_attempt = match next {
                Next::View => {
                    self.event(EventKind::View);
                    let view_q = self.view_q(view_index)?;
                    self.move_to_view(&view_q)?;
                    0
                }
                Next::PerceiveHere(k) => k,
            };
            self.event(EventKind::Perceive { review_attempt });
            let t_compute = Instant::now();
            let perception = match self.io.perceive(review_attempt) {
                Ok(p) => p,
                Err(e) => {
                    self.report.perception_failures += 1;
                    perception_failures += 1;
                    self.event(EventKind::PerceptionFailed {
                        error: e.to_string(),
                    });
                    if perception_failures >= self.settings.perception_failures_to_stop {
                        return Ok(StopReason::PerceptionFailing {
                            detail: e.to_string(),
                        });
                    }
                    next = Next::View;
                    continue;
                }
            };
            if perception.input.objects.is_empty() {
                empty_views += 1;
                self.event(EventKind::NothingDetected);
                self.report.compute_time += t_compute.elapsed().as_secs_f64();
                view_index += 1;
                if empty_views >= empty_to_stop {
                    return Ok(StopReason::BinEmpty);
                }
                next = Next::View;
                continue;
            }
            empty_views = 0;
            let q0 = self.start_q()?;
            let attempt_index = self.report.attempts.len() as u32;
            let (input, skipped) = match self.without_avoided(&perception, attempt_index) {
                Ok(x) => x,
                Err(reason) => {
                    // Garbage the perception layer rejects counts as a perception failure.
                    self.report.perception_failures += 1;
                    perception_failures += 1;
                    self.event(EventKind::PerceptionRejected {
                        reason: reason.clone(),
                    });
                    self.report.compute_time += t_compute.elapsed().as_secs_f64();
                    if perception_failures >= self.settings.perception_failures_to_stop {
                        return Ok(StopReason::PerceptionFailing { detail: reason });
                    }
                    next = Next::View;
                    continue;
                }
            };
            if input.objects.is_empty() {
                self.report.compute_time += t_compute.elapsed().as_secs_f64();
                if self.expire_temporary_avoids(attempt_index) {
                    // Avoidance is a preference: with nothing else in view, retry now rather
                    // than wait for attempts that cannot happen.
                    self.event(EventKind::RetryAvoided {
                        avoided: skipped,
                        besides_none: true,
                    });
                    next = Next::PerceiveHere(review_attempt);
                    continue;
                }
                let detail = Infeasible::AllAvoided { avoided: skipped };
                self.event(EventKind::AllAvoided { avoided: skipped });
                infeasible_views += 1;
                self.report.infeasible_views += 1;
                view_index += 1;
                if infeasible_views >= infeasible_to_stop {
                    return Ok(StopReason::NoFeasibleGrasp { detail });
                }
                next = Next::View;
                continue;
            }
            let depth = perception.depth.as_ref().map(|(d, c)| (d, *c));
            let pick = match plan_pick(self.cell, self.scene, &input, depth, &q0, self.plan) {
                Ok(p) => p,
                Err(e) => {
                    self.report.perception_failures += 1;
                    perception_failures += 1;
                    self.event(EventKind::PlanRejectedInput {
                        error: e.to_string(),
                    });
                    self.report.compute_time += t_compute.elapsed().as_secs_f64();
                    if perception_failures >= self.settings.perception_failures_to_stop {
                        return Ok(StopReason::PerceptionFailing {
                            detail: e.to_string(),
                        });
                    }
                    next = Next::View;
                    continue;
                }
            };
            perception_failures = 0;
            let compute = t_compute.elapsed().as_secs_f64();
            self.report.compute_time += compute;
            match pick.motion {
                PickMotion::Review { plan, .. } => {
                    self.report.reviews += 1;
                    self.event(EventKind::Review {
                        review_attempt: review_attempt + 1,
                    });
                    let n = plan.result.samples.len();
                    self.io.execute(&plan.result.samples, 0..n)?;
                    self.review_unwind
                        .push(plan.result.samples.reversed(Phase::ToView));
                    next = Next::PerceiveHere(review_attempt + 1);
                }
                PickMotion::None
                    if pick.grasps.review.is_some()
                        && review_attempt < self.cell.perception.review.max_attempts =>
                {
                    // The re-view itself cannot be flown: perceive here again as if the re-views
                    // were spent, so perception falls back to the objects it can grasp now.
                    let max = self.cell.perception.review.max_attempts;
                    self.event(EventKind::ReviewInfeasible {
                        reason: pick
                            .tried
                            .last()
                            .map_or(String::new(), |t| t.reason.clone()),
                    });
                    next = Next::PerceiveHere(max);
                }
                PickMotion::None => {
                    // In order: retry what is only avoided for a while, else nudge an object
                    // off a wall, else count the view as infeasible.
                    if skipped > 0 && self.expire_temporary_avoids(attempt_index) {
                        self.event(EventKind::RetryAvoided {
                            avoided: skipped,
                            besides_none: false,
                        });
                        next = Next::PerceiveHere(review_attempt);
                        continue;
                    }
                    if nudges_in_a_row < self.settings.max_nudges_in_a_row
                        && self.try_nudge(&pick.grasps, &q0)?
                    {
                        nudges_in_a_row += 1;
                        next = Next::View;
                        continue;
                    }
                    infeasible_views += 1;
                    self.report.infeasible_views += 1;
                    view_index += 1;
                    let detail = match pick.tried.last() {
                        Some(_) => {
                            let mut reasons: Vec<TriedReason> = Vec::new();
                            for t in &pick.tried {
                                let r = TriedReason {
                                    grasp: t.grasp.clone(),
                                    reason: t.reason.clone(),
                                };
                                if !reasons.contains(&r) && reasons.len() < 4 {
                                    reasons.push(r);
                                }
                            }
                            Infeasible::OptionsTried {
                                tried: pick.tried.len(),
                                reasons,
                            }
                        }
                        None => Infeasible::NoCandidate {
                            rejected: pick.grasps.rejected.iter().take(3).cloned().collect(),
                        },
                    };
                    self.event(EventKind::NothingFeasible {
                        why: detail.clone(),
                    });
                    if infeasible_views >= infeasible_to_stop {
                        return Ok(StopReason::NoFeasibleGrasp { detail });
                    }
                    next = Next::View;
                }
                PickMotion::Grasp {
                    candidate,
                    variant,
                    plan,
                    unexplained_depth_points,
                    ..
                } => {
                    infeasible_views = 0;
                    nudges_in_a_row = 0;
                    view_index = 0;
                    let c = &pick.grasps.candidates[candidate];
                    let p = c.base_T_object.translation.vector;
                    let mut attempt = Attempt {
                        index: attempt_index,
                        object_id: c.object_id,
                        grasp: c.grasp_name.clone(),
                        variant,
                        object_position: [p.x, p.y, p.z],
                        start_time: self.io.time(),
                        end_time: 0.0,
                        reviews: review_attempt,
                        outcome: PickOutcome::Missed,
                        compute_time: compute,
                        max_tracking_error: 0.0,
                        unexplained_depth_points,
                    };
                    let samples = &plan.result.samples;
                    let mut held = held_object(self.cell, c, &plan.path.base_T_grasp)?;
                    if let Some(k) = samples.grasp_sample() {
                        held = held.gripped_at(self.cell.world_T_base * samples.reached[k]);
                    }
                    attempt.outcome =
                        match self.execute_pick(&plan.result.samples, &held, &mut attempt) {
                            Ok(o) => o,
                            Err(Stop::Io(e)) => {
                                attempt.end_time = self.io.time();
                                attempt.outcome = PickOutcome::Fault {
                                    detail: e.to_string(),
                                };
                                self.report.attempts.push(attempt);
                                return Err(Stop::Io(e));
                            }
                            Err(e) => return Err(e),
                        };
                    attempt.end_time = self.io.time();
                    if attempt.outcome != PickOutcome::Placed {
                        self.avoid(&attempt);
                    }
                    self.event(EventKind::Pick {
                        attempt: attempt_index,
                        outcome: attempt.outcome.clone(),
                    });
                    self.report.attempts.push(attempt);
                    next = Next::View;
                }
            }
        }
    }

    /// Execute → Close → Lift (→ back to view, as planned) → Place → release.
    fn execute_pick(
        &mut self,
        samples: &Trajectory,
        held: &HeldObject,
        attempt: &mut Attempt,
    ) -> Result<PickOutcome, Stop> {
        // The plan returns to the view pose: the re-view arcs are no way back any more.
        self.review_unwind.clear();
        let n = samples.len();
        // The grasp is the last sample of the near segment.
        let grasp_end = samples.grasp_sample().map_or(n, |k| k + 1);
        self.event(EventKind::Approach { samples: grasp_end });
        let e = self.io.execute(samples, 0..grasp_end)?;
        attempt.max_tracking_error = e.max_tracking_error;
        self.event(EventKind::Close);
        let sensor = self.io.grip()?;
        self.event(EventKind::Lift { gripper: sensor });
        let e = self.io.execute(samples, grasp_end..n)?;
        attempt.max_tracking_error = attempt.max_tracking_error.max(e.max_tracking_error);
        if sensor == GripSensor::Empty {
            self.io.release()?;
            return Ok(PickOutcome::Missed);
        }
        if e.lost_grip {
            self.io.release()?;
            return Ok(PickOutcome::Dropped {
                during: "lift".into(),
            });
        }
        self.event(EventKind::Place);
        let place_q = self.settings.place_q.clone();
        let e = self.joint_move_holding(&place_q, Phase::ToPlace, Some(held))?;
        attempt.max_tracking_error = attempt.max_tracking_error.max(e.max_tracking_error);
        if e.lost_grip {
            self.io.release()?;
            return Ok(PickOutcome::Dropped {
                during: "transfer".into(),
            });
        }
        let held = self.io.hold(self.settings.hold_at_place)?;
        self.io.release()?;
        Ok(match held {
            GripSensor::Holding => PickOutcome::Placed,
            GripSensor::Empty => PickOutcome::Dropped {
                during: "hold".into(),
            },
        })
    }

    fn avoid(&mut self, attempt: &Attempt) {
        let p = attempt.object_position;
        let until = attempt.index + 1 + self.settings.avoid_for_attempts;
        match self
            .avoided
            .iter_mut()
            .find(|a| dist(&a.position, &p) < self.settings.avoid_radius)
        {
            Some(a) => {
                a.failures += 1;
                a.position = p;
                a.until_attempt = if a.failures > self.settings.max_retries_per_object {
                    u32::MAX
                } else {
                    until
                };
            }
            None => self.avoided.push(Avoided {
                position: p,
                failures: 1,
                until_attempt: if self.settings.max_retries_per_object == 0 {
                    u32::MAX
                } else {
                    until
                },
            }),
        }
    }

    /// Plans and flies a nudge of an object near a wall; whether one was made.
    fn try_nudge(
        &mut self,
        grasps: &crate::perception::GraspReport,
        q0: &[f64],
    ) -> Result<bool, Stop> {
        let Some(settings) = self.settings.nudge else {
            return Ok(false);
        };
        let t = Instant::now();
        let nudge = plan_nudge(self.cell, self.scene, grasps, q0, self.plan, &settings)?;
        self.report.compute_time += t.elapsed().as_secs_f64();
        let n = match nudge {
            Ok(n) => n,
            Err(reasons) => {
                self.event(EventKind::NoNudge { reasons });
                return Ok(false);
            }
        };
        let d = n.direction;
        self.event(EventKind::Nudge {
            object_id: n.object_id,
            drag: settings.drag,
            direction: [d.x, d.y, d.z],
            away_from: n.away_from,
        });
        let samples = &n.plan.result.samples;
        // The nudge returns to the view pose (see `plan_nudge`).
        self.review_unwind.clear();
        self.io.execute(samples, 0..samples.len())?;
        self.report.nudges += 1;
        Ok(true)
    }

    /// Ends every temporary avoidance still active at `attempt` (permanent ones stay); whether
    /// there was one.
    fn expire_temporary_avoids(&mut self, attempt: u32) -> bool {
        let mut any = false;
        for a in &mut self.avoided {
            if a.until_attempt > attempt && a.until_attempt != u32::MAX {
                a.until_attempt = attempt;
                any = true;
            }
        }
        any
    }

    /// The perception input without the detections at avoided locations (estimated once here
    /// to find where each object is), and how many were dropped.
    fn without_avoided(
        &self,
        perception: &Perception,
        attempt: u32,
    ) -> Result<(PerceptionInput, usize), String> {
        let active: Vec<&Avoided> = self
            .avoided
            .iter()
            .filter(|a| a.until_attempt > attempt)
            .collect();
        if active.is_empty() {
            return Ok((perception.input.clone(), 0));
        }
        let depth = perception.depth.as_ref().map(|(d, c)| (d, *c));
        let cap = Capture::new(&perception.input, Some(&self.cell.robot), depth)
            .map_err(|e| e.to_string())?;
        let grasps = estimate_grasps(&self.cell.perception, &cap).map_err(|e| e.to_string())?;
        let mut drop_ids = Vec::new();
        for c in &grasps.candidates {
            let p = c.base_T_object.translation.vector;
            let p = [p.x, p.y, p.z];
            if active
                .iter()
                .any(|a| dist(&a.position, &p) < self.settings.avoid_radius)
            {
                drop_ids.push(c.object_id);
            }
        }
        let mut input = perception.input.clone();
        let before = input.objects.len();
        // Ids default to the index in `objects`: pin them before removing any.
        for i in 0..before {
            input.objects[i].id = Some(perception.input.object_id(i));
        }
        input
            .objects
            .retain(|d| !d.id.is_some_and(|id| drop_ids.contains(&id)));
        let dropped = before - input.objects.len();
        Ok((input, dropped))
    }
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (Vector3::from(*a) - Vector3::from(*b)).norm()
}
