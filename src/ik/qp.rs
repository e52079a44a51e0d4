//! Bounded differential IK as a QP (clarabel):
//!   min ||J qdot - (v_d + K e)||^2 + mu ||qdot||^2
//!   s.t. lb <= qdot <= ub,
//! with lb/ub from joint velocity limits, the position limits reachable in one step dt, and, when
//! the previous qdot is given, the acceleration limits.

use super::clik::{clik_step, ClikSettings, ClikStepInfo, Workspace};
use super::{non_negative, positive, IkError, Target};
use crate::model::RobotModel;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

#[derive(Debug, Clone, PartialEq)]
pub struct QpSettings {
    pub clik: ClikSettings,
    /// Regularisation mu on ||qdot||^2 (keeps P positive definite at singularities).
    pub regularisation: f64,
    pub max_iterations: u32,
}

impl Default for QpSettings {
    fn default() -> Self {
        QpSettings {
            clik: ClikSettings::default(),
            regularisation: 1e-6,
            max_iterations: 50,
        }
    }
}

impl QpSettings {
    pub fn validate(&self) -> Result<(), IkError> {
        self.clik.validate()?;
        non_negative("regularisation", self.regularisation)?;
        if self.max_iterations == 0 {
            return Err(IkError::InvalidSetting {
                field: "max_iterations",
                reason: "must be at least 1".into(),
            });
        }
        Ok(())
    }
}

/// The step's bounds context.
#[derive(Debug, Clone, Copy)]
pub struct QpBounds<'a> {
    /// Controller period (s).
    pub dt: f64,
    /// The previous qdot; when given, acceleration limits bound the change.
    pub qdot_prev: Option<&'a [f64]>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum QpStatus {
    /// The plain damped step was inside every bound; no QP was solved.
    Unconstrained,
    Solved,
    /// Solved to reduced accuracy; the returned qdot is clipped to the bounds by at most that
    /// accuracy.
    AlmostSolved,
    /// The bounds contradict each other (for example a joint already moving faster than it can
    /// brake within one step); names the first such joint.
    Infeasible {
        joint: Option<String>,
    },
    MaxIterations,
    NumericalError {
        detail: String,
    },
}

#[derive(Debug, Clone)]
pub struct QpStepResult {
    pub status: QpStatus,
    /// Joint velocities; inside [lb, ub] unless the status is infeasible or a failure.
    pub qdot: Vec<f64>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub iterations: u32,
    pub info: ClikStepInfo,
}

impl QpStepResult {
    pub fn ok(&self) -> bool {
        matches!(
            self.status,
            QpStatus::Unconstrained | QpStatus::Solved | QpStatus::AlmostSolved
        )
    }
}

fn step_bounds(
    model: &RobotModel,
    q: &[f64],
    bounds: &QpBounds,
) -> Result<(Vec<f64>, Vec<f64>), IkError> {
    positive("dt", bounds.dt)?;
    let n = model.dof();
    if let Some(prev) = bounds.qdot_prev {
        if prev.len() != n {
            return Err(IkError::WrongLength {
                what: "qdot_prev",
                expected: n,
                got: prev.len(),
            });
        }
    }
    let mut lb = vec![0.0; n];
    let mut ub = vec![0.0; n];
    for i in 0..n {
        let l = &model.limits[i];
        let v = l.velocity.ok_or_else(|| IkError::MissingLimit {
            joint: model.joint_names[i].clone(),
            what: "velocity",
        })?;
        let mut lo = (-v).max((l.lower - q[i]) / bounds.dt);
        let mut hi = v.min((l.upper - q[i]) / bounds.dt);
        if let Some(prev) = bounds.qdot_prev {
            let a = l.acceleration.ok_or_else(|| IkError::MissingLimit {
                joint: model.joint_names[i].clone(),
                what: "acceleration",
            })?;
            lo = lo.max(prev[i] - a * bounds.dt);
            hi = hi.min(prev[i] + a * bounds.dt);
        }
        lb[i] = lo;
        ub[i] = hi;
    }
    Ok((lb, ub))
}

/// Solves the bounded QP step outright (use [`bounded_step`] to try the cheap step first).
pub fn qp_step(
    model: &RobotModel,
    ws: &mut Workspace,
    q: &[f64],
    target: &Target,
    settings: &QpSettings,
    bounds: &QpBounds,
) -> Result<QpStepResult, IkError> {
    settings.validate()?;
    let n = model.dof();
    let mut qdot = vec![0.0; n];
    // The plain step also evaluates J and the task error b = v_d + K e.
    let info = clik_step(model, ws, q, target, &settings.clik, &mut qdot)?;
    let (lb, ub) = step_bounds(model, q, bounds)?;
    solve_bounded(model, ws, target, settings, info, lb, ub)
}

/// The plain damped step when it respects every bound, the QP otherwise.
pub fn bounded_step(
    model: &RobotModel,
    ws: &mut Workspace,
    q: &[f64],
    target: &Target,
    settings: &QpSettings,
    bounds: &QpBounds,
) -> Result<QpStepResult, IkError> {
    settings.validate()?;
    let n = model.dof();
    let mut qdot = vec![0.0; n];
    let info = clik_step(model, ws, q, target, &settings.clik, &mut qdot)?;
    let (lb, ub) = step_bounds(model, q, bounds)?;
    if (0..n).all(|i| qdot[i] >= lb[i] && qdot[i] <= ub[i]) {
        return Ok(QpStepResult {
            status: QpStatus::Unconstrained,
            qdot,
            lower: lb,
            upper: ub,
            iterations: 0,
            info,
        });
    }
    solve_bounded(model, ws, target, settings, info, lb, ub)
}

fn solve_bounded(
    model: &RobotModel,
    ws: &Workspace,
    target: &Target,
    settings: &QpSettings,
    info: ClikStepInfo,
    lb: Vec<f64>,
    ub: Vec<f64>,
) -> Result<QpStepResult, IkError> {
    let n = model.dof();
    if let Some(i) = (0..n).find(|&i| lb[i] > ub[i]) {
        return Ok(QpStepResult {
            status: QpStatus::Infeasible {
                joint: Some(model.joint_names[i].clone()),
            },
            qdot: vec![0.0; n],
            lower: lb,
            upper: ub,
            iterations: 0,
            info,
        });
    }
    let g = &settings.clik;
    let lin = target.linear_velocity + info.position_error * g.gain_position;
    let ang = target.angular_velocity + info.orientation_error * g.gain_orientation;
    let b = nalgebra::Vector6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z);
    let jac = ws.kin.jacobian_columns();

    // P = J^T J + mu I, upper triangle, column by column.
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::with_capacity(n * (n + 1) / 2);
    let mut nzval = Vec::with_capacity(n * (n + 1) / 2);
    colptr.push(0);
    for j in 0..n {
        for i in 0..=j {
            rowval.push(i);
            let mut v = jac[i].dot(&jac[j]);
            if i == j {
                v += settings.regularisation;
            }
            nzval.push(v);
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(n, n, colptr, rowval, nzval);
    let c: Vec<f64> = (0..n).map(|i| -jac[i].dot(&b)).collect();

    // A x + s = h, s >= 0:  x_i + s = ub_i,  -x_i + s = -lb_i; infinite bounds are left out.
    let mut rows_of_col: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    let mut h = Vec::new();
    for i in 0..n {
        if ub[i].is_finite() {
            rows_of_col[i].push((h.len(), 1.0));
            h.push(ub[i]);
        }
        if lb[i].is_finite() {
            rows_of_col[i].push((h.len(), -1.0));
            h.push(-lb[i]);
        }
    }
    let m = h.len();
    let mut a_colptr = vec![0];
    let mut a_rows = Vec::new();
    let mut a_vals = Vec::new();
    for col in &rows_of_col {
        for &(r, v) in col {
            a_rows.push(r);
            a_vals.push(v);
        }
        a_colptr.push(a_rows.len());
    }
    let a = CscMatrix::new(m, n, a_colptr, a_rows, a_vals);
    let cones = [SupportedConeT::NonnegativeConeT(m)];
    let solver_settings = DefaultSettings {
        verbose: false,
        max_iter: settings.max_iterations,
        ..DefaultSettings::default()
    };
    let mut solver = match DefaultSolver::new(&p, &c, &a, &h, &cones, solver_settings) {
        Ok(s) => s,
        Err(e) => {
            return Ok(QpStepResult {
                status: QpStatus::NumericalError {
                    detail: e.to_string(),
                },
                qdot: vec![0.0; n],
                lower: lb,
                upper: ub,
                iterations: 0,
                info,
            })
        }
    };
    solver.solve();
    let sol = &solver.solution;
    let status = match sol.status {
        SolverStatus::Solved => QpStatus::Solved,
        SolverStatus::AlmostSolved => QpStatus::AlmostSolved,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            QpStatus::Infeasible { joint: None }
        }
        SolverStatus::MaxIterations | SolverStatus::MaxTime => QpStatus::MaxIterations,
        other => QpStatus::NumericalError {
            detail: format!("{other:?}"),
        },
    };
    let mut qdot = sol.x.clone();
    if matches!(status, QpStatus::Solved | QpStatus::AlmostSolved) {
        // Interior-point iterates sit within solver tolerance of the bounds; project so that
        // the bound is honoured exactly.
        for i in 0..n {
            qdot[i] = qdot[i].clamp(lb[i], ub[i]);
        }
    }
    Ok(QpStepResult {
        status,
        qdot,
        lower: lb,
        upper: ub,
        iterations: sol.iterations,
        info,
    })
}
