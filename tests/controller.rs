//! The controller against a scripted cell: perception is the synthetic renderer of the objects
//! still in the bin (seen from the current joint reading), the arm follows every command
//! exactly, and the gripper's result for each grip is scripted. No physics: these tests are
//! about the state machine's decisions.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use pickcell::cell::controller::EventKind;
use pickcell::cell::{check_motion, plan_pick, CellConfig, PickMotion};
use pickcell::cell::{
    collision_scene, plan_settings, run_controller, Cell, CellIo, ControllerSettings, Execution,
    GripSensor, IoError, Perception, PickOutcome, StopReason,
};
use pickcell::model::ShapeGeometry;
use pickcell::perception::synthetic::SyntheticSettings;
use pickcell::perception::PerceptionInput;
use pickcell::spatial::Pose;
use pickcell::trajectory::{plan_joint_move, Phase, Trajectory};
use std::ops::Range;

struct ScriptedCell<'a> {
    cell: &'a Cell,
    /// Objects still in the bin (world frame).
    objects: Vec<Pose>,
    q: Vec<f64>,
    time: f64,
    /// Result of each grip, in order; `Holding` once the script is spent.
    grips: Vec<GripSensor>,
    holding: bool,
    /// Perception sees nothing while the arm is at this configuration.
    blind_at: Option<Vec<f64>>,
    captures: u64,
    /// Captures returned as they are, in order, before the synthetic renderer takes over.
    replay: Vec<Perception>,
    /// Every motion executed: (phase of its first sample, first and last configuration).
    executed: Vec<(Phase, Vec<f64>, Vec<f64>)>,
}

impl<'a> ScriptedCell<'a> {
    fn new(cell: &'a Cell, objects: Vec<Pose>, grips: Vec<GripSensor>) -> ScriptedCell<'a> {
        ScriptedCell {
            cell,
            objects,
            q: cell.view_configurations[0].clone(),
            time: 0.0,
            grips,
            holding: false,
            blind_at: None,
            captures: 0,
            replay: Vec::new(),
            executed: Vec::new(),
        }
    }
}

impl CellIo for ScriptedCell<'_> {
    fn time(&self) -> f64 {
        self.time
    }

    fn read_joints(&mut self) -> Result<Vec<f64>, IoError> {
        Ok(self.q.clone())
    }

    fn perceive(&mut self, review_attempt: u32) -> Result<Perception, IoError> {
        self.captures += 1;
        if !self.replay.is_empty() {
            let mut p = self.replay.remove(0);
            p.input.review_attempt = review_attempt;
            return Ok(p);
        }
        let blind = self
            .blind_at
            .as_ref()
            .is_some_and(|b| b.iter().zip(&self.q).all(|(a, q)| (a - q).abs() < 1e-6));
        let objects: &[Pose] = if blind { &[] } else { &self.objects };
        let s = SyntheticSettings {
            seed: self.captures,
            ..SyntheticSettings::default()
        };
        let cap = self
            .cell
            .synthetic_capture(&self.q, objects, &s)
            .ok_or_else(|| IoError {
                device: "camera",
                message: "no camera pose at this configuration".into(),
            })?;
        let mut input = cap.input;
        input.review_attempt = review_attempt;
        Ok(Perception {
            input,
            depth: cap.depth.map(|d| (d, cap.depth_camera)),
        })
    }

    fn execute(
        &mut self,
        trajectory: &Trajectory,
        range: Range<usize>,
    ) -> Result<Execution, IoError> {
        let end = range.end.min(trajectory.len());
        if end > range.start {
            self.executed.push((
                trajectory.phase[range.start],
                trajectory.q_at(range.start).to_vec(),
                trajectory.q_at(end - 1).to_vec(),
            ));
            self.q = trajectory.q_at(end - 1).to_vec();
            self.time += (end - range.start) as f64 * trajectory.dt;
        }
        Ok(Execution::default())
    }

    fn grip(&mut self) -> Result<GripSensor, IoError> {
        let g = if self.grips.is_empty() {
            GripSensor::Holding
        } else {
            self.grips.remove(0)
        };
        self.holding = g == GripSensor::Holding && !self.objects.is_empty();
        self.time += 0.5;
        Ok(if self.holding {
            GripSensor::Holding
        } else {
            GripSensor::Empty
        })
    }

    fn hold(&mut self, duration: f64) -> Result<GripSensor, IoError> {
        self.time += duration;
        Ok(if self.holding {
            GripSensor::Holding
        } else {
            GripSensor::Empty
        })
    }

    fn release(&mut self) -> Result<(), IoError> {
        if self.holding {
            // One object per scene here: the one held leaves the bin.
            self.objects.remove(0);
        }
        self.holding = false;
        self.time += 0.5;
        Ok(())
    }
}

fn in_bin(cell: &Cell, x: f64, y: f64, z: f64, yaw: f64) -> Pose {
    cell.config.bin.world_T_bin
        * Pose::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
}

fn settings(cell: &Cell) -> ControllerSettings {
    let mut place = cell.view_configurations[0].clone();
    place[0] += 1.0;
    ControllerSettings::new(place, 1.0 / cell.config.motion.controller_rate_hz)
}

#[test]
fn an_avoided_object_is_retried_when_nothing_else_is_in_view() {
    let cell = Cell::resolve("aubo_i3_bobbins").unwrap();
    let scene = collision_scene(&cell).unwrap();
    let plan = plan_settings(&cell).unwrap();
    let bobbin = in_bin(&cell, 0.0, 0.0, 0.016, 0.3);
    // The first grip misses; the object is then avoided for two attempts, which cannot happen
    // while it is the only one: the controller must retry it rather than give up.
    let mut io = ScriptedCell::new(&cell, vec![bobbin], vec![GripSensor::Empty]);
    let report = run_controller(&cell, &scene, &plan, &settings(&cell), &mut io).unwrap();
    let outcomes: Vec<&PickOutcome> = report.attempts.iter().map(|a| &a.outcome).collect();
    assert_eq!(report.attempts.len(), 2, "{outcomes:?} {:?}", report.stop);
    assert_eq!(report.attempts[0].outcome, PickOutcome::Missed);
    assert_eq!(report.attempts[1].outcome, PickOutcome::Placed);
    assert_eq!(report.stop, StopReason::BinEmpty);
    assert!(io.objects.is_empty());
    assert!(report
        .events
        .iter()
        .any(|e| matches!(e.kind, EventKind::RetryAvoided { .. })));
}

#[test]
fn an_object_that_keeps_failing_is_given_up_after_its_retries() {
    let cell = Cell::resolve("aubo_i3_bobbins").unwrap();
    let scene = collision_scene(&cell).unwrap();
    let plan = plan_settings(&cell).unwrap();
    let bobbin = in_bin(&cell, 0.0, 0.0, 0.016, 0.3);
    let s = settings(&cell);
    let mut io = ScriptedCell::new(&cell, vec![bobbin], vec![GripSensor::Empty; 10]);
    let report = run_controller(&cell, &scene, &plan, &s, &mut io).unwrap();
    // The first try and `max_retries_per_object` retries, then it is skipped for good.
    assert_eq!(
        report.attempts.len() as u32,
        1 + s.max_retries_per_object,
        "{:?}",
        report.stop
    );
    assert!(report
        .attempts
        .iter()
        .all(|a| a.outcome == PickOutcome::Missed));
    assert!(
        matches!(report.stop, StopReason::NoFeasibleGrasp { .. }),
        "{:?}",
        report.stop
    );
    assert_eq!(io.objects.len(), 1);
}

#[test]
fn an_empty_view_moves_on_to_the_next_view_pose() {
    let cell = Cell::resolve("panda_auto_parts").unwrap();
    assert!(cell.view_configurations.len() >= 2);
    let scene = collision_scene(&cell).unwrap();
    let plan = plan_settings(&cell).unwrap();
    let part = in_bin(&cell, 0.0, 0.0, 0.006, 0.2);
    let mut io = ScriptedCell::new(&cell, vec![part], vec![]);
    // From the first view pose the camera sees nothing (as if the part were out of its view).
    io.blind_at = Some(cell.view_configurations[0].clone());
    let report = run_controller(&cell, &scene, &plan, &settings(&cell), &mut io).unwrap();
    assert_eq!(report.placed(), 1, "{:?}", report.stop);
    assert_eq!(report.stop, StopReason::BinEmpty);
    // And the empty bin is only declared after a look from every view pose.
    let empty = report
        .events
        .iter()
        .filter(|e| e.kind == EventKind::NothingDetected)
        .count();
    assert!(
        empty
            >= settings(&cell)
                .empty_views_to_stop
                .max(cell.view_configurations.len() as u32) as usize
    );
}

fn close(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6)
}

/// After a re-view arc, the direct joint move to the next view pose is blocked (an obstacle is
/// put on it): the controller flies the arc backwards, then moves on, instead of stopping.
#[test]
fn a_blocked_way_back_from_a_review_retraces_the_arc() {
    let base = Cell::resolve("panda_auto_parts").unwrap();
    assert!(base.view_configurations.len() >= 2);
    let dir = std::path::Path::new("tests/data/perception");
    let input =
        PerceptionInput::from_file(&dir.join("panda_auto_parts_few_keypoints.json")).unwrap();
    let depth = input.load_depth(dir).unwrap();
    let capture = Perception {
        input: input.clone(),
        depth: depth.clone(),
    };
    let (view0, view1) = (
        base.view_configurations[0].clone(),
        base.view_configurations[1].clone(),
    );
    // The re-view the controller will fly from view 0, and the direct way from its end to view 1.
    let plan = plan_settings(&base).unwrap();
    let scene = collision_scene(&base).unwrap();
    let d = depth.as_ref().map(|(img, cam)| (img, *cam));
    let pick = plan_pick(&base, &scene, &input, d, &view0, &plan).unwrap();
    let PickMotion::Review { plan: review, .. } = &pick.motion else {
        panic!("expected a re-view: {:?}", pick.tried);
    };
    let arc = &review.result.samples;
    let arc_end = arc.q_at(arc.len() - 1).to_vec();
    let settings = settings(&base);
    let direct = plan_joint_move(
        &base.robot,
        &arc_end,
        &view1,
        Phase::ToView,
        &settings.transfer,
    )
    .unwrap();
    let around = plan_joint_move(
        &base.robot,
        &view0,
        &view1,
        Phase::ToView,
        &settings.transfer,
    )
    .unwrap();
    // A small post on the direct move (at its TCP) that the arc and the move from view 0 to
    // view 1 clear: the first such point along the direct move.
    let with_post = |(k, radius): (usize, f64)| {
        let p = base.world_T_base * base.base_T_tcp(direct.q_at(k)).unwrap().translation.vector;
        let mut config: CellConfig = base.config.clone();
        config.obstacles.push(pickcell::cell::ObstacleConfig {
            name: "post".into(),
            world_T_obstacle: Pose::from_parts(Translation3::from(p), UnitQuaternion::identity()),
            shape: ShapeGeometry::Sphere { radius },
            allowed_contacts: Vec::new(),
        });
        let cell = Cell::new(config).unwrap();
        let scene = collision_scene(&cell).unwrap();
        let clear = |t: &Trajectory| check_motion(&cell, &scene, t, None).unwrap().clear;
        (!clear(&direct) && clear(arc) && clear(&around)).then_some((cell, scene))
    };
    // The arc ends near view 0 (the circle's radius away), so the two ways part only a little:
    // try small posts too.
    let (cell, scene) = [0.02, 0.01, 0.005]
        .into_iter()
        .flat_map(|r| (0..direct.len()).step_by(10).map(move |k| (k, r)))
        .find_map(with_post)
        .expect("a point of the direct move that blocks only it");

    // The capture asks for a re-view; after it the camera sees nothing (the part is out of
    // view), so the controller goes on to view pose 1.
    let mut io = ScriptedCell::new(&cell, Vec::new(), vec![]);
    io.replay = vec![capture];
    let report = run_controller(&cell, &scene, &plan, &settings, &mut io).unwrap();
    assert_eq!(report.stop, StopReason::BinEmpty, "{:?}", report.events);
    assert_eq!(report.reviews, 1);
    assert!(
        report
            .events
            .iter()
            .any(|e| matches!(e.kind, EventKind::ViewUnwind { arcs: 1, .. })),
        "{:?}",
        report.events
    );
    // The arc out, the same arc back, then view 0 → view 1.
    let k = io
        .executed
        .iter()
        .position(|(p, _, _)| *p == Phase::ReviewArc)
        .unwrap();
    let (_, out_start, out_end) = &io.executed[k];
    let (back_phase, back_start, back_end) = &io.executed[k + 1];
    assert_eq!(*back_phase, Phase::ToView);
    assert!(close(back_start, out_end) && close(back_end, out_start));
    assert!(close(out_start, &view0));
    let (_, to_start, to_end) = &io.executed[k + 2];
    assert!(close(to_start, &view0) && close(to_end, &view1));
}
