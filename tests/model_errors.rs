//! URDF loading: every malformed input gives its own `ModelError` variant, and the message
//! names the offending joint, link or file. The bad URDFs live in `tests/data/bad_urdf/`; each
//! is a small variation of `valid_arm.urdf` and says in a comment which error it must raise.
#![allow(non_snake_case)]

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pickcell::kinematics::{base_T_link, forward_kinematics, jacobian, Data};
use pickcell::model::{JointKind, ModelError, RobotModel};
use std::f64::consts::FRAC_PI_2;
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/bad_urdf")
        .join(name)
}

fn load(name: &str, base: &str, tip: &str) -> Result<RobotModel, ModelError> {
    RobotModel::from_urdf_file(&fixture(name), base, tip)
}

/// The error of a fixture that must fail, with its Display message.
fn fail(name: &str, base: &str, tip: &str) -> (ModelError, String) {
    match load(name, base, tip) {
        Ok(m) => panic!(
            "{name}: loaded a chain of {} joints ({:?}) but must fail",
            m.dof(),
            m.joint_names
        ),
        Err(e) => {
            let msg = e.to_string();
            (e, msg)
        }
    }
}

fn assert_names(msg: &str, needles: &[&str]) {
    for n in needles {
        assert!(msg.contains(n), "message {msg:?} does not name {n:?}");
    }
}

#[test]
fn valid_arm_loads() {
    // Sanity for the base fixture: all the bad cases below differ from it in one place.
    let m = load("valid_arm.urdf", "base", "tool").unwrap();
    assert_eq!(m.joint_names, ["shoulder", "elbow"]);
    let mut d = Data::new(&m);
    // By hand: 0.2 + 0.3 + 0.25 along z at q = 0.
    let p = forward_kinematics(&m, &mut d, &[0.0, 0.0]).unwrap().t;
    assert!((p - Vector3::new(0.0, 0.0, 0.75)).norm() < 1e-15, "{p}");
}

#[test]
fn missing_file_is_io_error_naming_the_path() {
    let path = fixture("does_not_exist.urdf");
    let err = RobotModel::from_urdf_file(&path, "base", "tool").unwrap_err();
    assert!(
        matches!(&err, ModelError::Io { path: p, .. } if *p == path),
        "{err:?}"
    );
    assert_names(&err.to_string(), &[&path.display().to_string()]);
}

#[test]
fn malformed_xml_names_the_file() {
    let (err, msg) = fail("malformed_xml.urdf", "base", "upper");
    assert!(
        matches!(&err, ModelError::Xml { origin: Some(p), .. } if *p == fixture("malformed_xml.urdf")),
        "{err:?}"
    );
    assert_names(&msg, &["malformed_xml.urdf"]);
}

#[test]
fn malformed_xml_from_text_is_xml_error() {
    let err = RobotModel::from_urdf_str("<robot name='x'><link name='a'>", "a", "a").unwrap_err();
    assert!(
        matches!(err, ModelError::Xml { origin: None, .. }),
        "{err:?}"
    );
}

#[test]
fn base_not_found() {
    let (err, msg) = fail("valid_arm.urdf", "no_such_base", "tool");
    assert!(
        matches!(&err, ModelError::LinkNotFound { role: "base", link, available }
            if link == "no_such_base" && available.contains(&"upper".to_string())),
        "{err:?}"
    );
    assert_names(&msg, &["base", "'no_such_base'"]);
}

#[test]
fn tip_not_found() {
    let (err, msg) = fail("valid_arm.urdf", "base", "no_such_tip");
    assert!(
        matches!(&err, ModelError::LinkNotFound { role: "tip", link, .. } if link == "no_such_tip"),
        "{err:?}"
    );
    assert_names(&msg, &["tip", "'no_such_tip'"]);
}

#[test]
fn tip_on_sibling_branch_is_no_serial_chain() {
    // Both branches load on their own ...
    assert_eq!(load("branched.urdf", "base", "fore_a").unwrap().dof(), 2);
    assert_eq!(load("branched.urdf", "base", "fore_b").unwrap().dof(), 2);
    // ... but fore_a is not an ancestor of fore_b.
    let (err, msg) = fail("branched.urdf", "fore_a", "fore_b");
    assert!(
        matches!(&err, ModelError::NoSerialChain { base, tip } if base == "fore_a" && tip == "fore_b"),
        "{err:?}"
    );
    assert_names(&msg, &["'fore_a'", "'fore_b'"]);
    // Nor is a descendant an ancestor: the chain cannot run upwards.
    let (err, _) = fail("branched.urdf", "fore_a", "base");
    assert!(matches!(err, ModelError::NoSerialChain { .. }), "{err:?}");
}

#[test]
fn floating_joint_on_chain_is_unsupported() {
    let (err, msg) = fail("floating_joint.urdf", "base", "tool");
    assert!(
        matches!(&err, ModelError::UnsupportedJointType { joint, kind } if joint == "elbow" && kind == "floating"),
        "{err:?}"
    );
    assert_names(&msg, &["'elbow'", "floating"]);
}

#[test]
fn planar_joint_on_chain_is_unsupported() {
    let (err, msg) = fail("planar_joint.urdf", "base", "tool");
    assert!(
        matches!(&err, ModelError::UnsupportedJointType { joint, kind } if joint == "elbow" && kind == "planar"),
        "{err:?}"
    );
    assert_names(&msg, &["'elbow'", "planar"]);
}

#[test]
fn unsupported_joints_and_mimics_off_the_chain_are_fine() {
    let m = load("off_chain_extras.urdf", "base", "tool").unwrap();
    assert_eq!(m.joint_names, ["shoulder", "elbow"]);
    // The finger branch on its own holds a mimic joint on the chain, which is refused.
    let (err, _) = fail("off_chain_extras.urdf", "base", "finger_link");
    assert!(
        matches!(&err, ModelError::MimicOnChain { joint, mimics } if joint == "finger" && mimics == "finger_drive"),
        "{err:?}"
    );
    // The floating object as the tip: the only joint on the chain is unsupported.
    let (err, _) = fail("off_chain_extras.urdf", "base", "object");
    assert!(
        matches!(&err, ModelError::UnsupportedJointType { joint, .. } if joint == "object_joint"),
        "{err:?}"
    );
}

#[test]
fn nan_in_origin_is_not_finite() {
    let (err, msg) = fail("nan_origin.urdf", "base", "tool");
    assert!(
        matches!(&err, ModelError::NotFinite { element: "joint", name, field, value }
            if name == "elbow" && field == "origin xyz[1]" && value.is_nan()),
        "{err:?}"
    );
    assert_names(&msg, &["'elbow'", "origin xyz"]);
}

#[test]
fn inf_in_limit_is_not_finite() {
    let (err, msg) = fail("inf_limit.urdf", "base", "tool");
    assert!(
        matches!(&err, ModelError::NotFinite { element: "joint", name, field, value }
            if name == "elbow" && field == "limit upper" && *value == f64::INFINITY),
        "{err:?}"
    );
    assert_names(&msg, &["'elbow'", "limit upper"]);
}

#[test]
fn lower_above_upper_is_limits_inverted() {
    let (err, msg) = fail("limits_inverted.urdf", "base", "tool");
    assert!(
        matches!(&err, ModelError::LimitsInverted { joint, lower, upper }
            if joint == "elbow" && *lower == 1.5 && *upper == -1.5),
        "{err:?}"
    );
    assert_names(&msg, &["'elbow'"]);
}

#[test]
fn inverted_limit_off_the_chain_does_not_panic() {
    // k's Range::new asserts lower <= upper for every joint it converts, fixed ones included,
    // so the whole tree must be checked before k sees it. Ignoring the meaningless range of a
    // fixed joint or refusing it are both acceptable; a panic is not.
    let result =
        std::panic::catch_unwind(|| load("limits_inverted_off_chain.urdf", "base", "tool"));
    match result {
        Err(_) => panic!("loading limits_inverted_off_chain.urdf panicked"),
        Ok(Ok(m)) => assert_eq!(m.dof(), 2),
        Ok(Err(e)) => {
            assert!(
                matches!(&e, ModelError::LimitsInverted { joint, .. } if joint == "camera_mount"),
                "{e:?}"
            );
        }
    }
}

#[test]
fn negative_velocity_is_negative_limit() {
    let (err, msg) = fail("negative_velocity.urdf", "base", "tool");
    assert!(
        matches!(&err, ModelError::NegativeLimit { joint, field: "velocity", value }
            if joint == "elbow" && *value == -1.5),
        "{err:?}"
    );
    assert_names(&msg, &["'elbow'", "velocity"]);
}

#[test]
fn mimic_joint_on_chain_is_refused() {
    let (err, msg) = fail("mimic_on_chain.urdf", "base", "tool");
    assert!(
        matches!(&err, ModelError::MimicOnChain { joint, mimics } if joint == "elbow" && mimics == "shoulder"),
        "{err:?}"
    );
    assert_names(&msg, &["'elbow'", "'shoulder'"]);
    // The part of the chain before the mimic joint is fine.
    assert_eq!(
        load("mimic_on_chain.urdf", "base", "upper").unwrap().dof(),
        1
    );
}

#[test]
fn mimic_of_missing_joint_is_refused() {
    // The mimic joint is off the chain base -> tool: the whole tree is validated (k would
    // panic on it otherwise).
    let (err, msg) = fail("mimic_missing.urdf", "base", "tool");
    assert!(
        matches!(&err, ModelError::MimicTargetMissing { joint, mimics }
            if joint == "finger" && mimics == "finger_drive"),
        "{err:?}"
    );
    assert_names(&msg, &["'finger'", "'finger_drive'"]);
}

#[test]
fn zero_axis_is_refused() {
    let (err, msg) = fail("zero_axis.urdf", "base", "tool");
    assert!(
        matches!(&err, ModelError::ZeroAxis { joint } if joint == "elbow"),
        "{err:?}"
    );
    assert_names(&msg, &["'elbow'"]);
}

#[test]
fn duplicate_link_name() {
    let (err, msg) = fail("duplicate_link.urdf", "base", "tool");
    assert!(
        matches!(&err, ModelError::DuplicateName { kind: "link", name } if name == "fore"),
        "{err:?}"
    );
    assert_names(&msg, &["link", "'fore'"]);
}

#[test]
fn duplicate_joint_name() {
    let (err, msg) = fail("duplicate_joint.urdf", "base", "tool");
    assert!(
        matches!(&err, ModelError::DuplicateName { kind: "joint", name } if name == "elbow"),
        "{err:?}"
    );
    assert_names(&msg, &["joint", "'elbow'"]);
}

#[test]
fn link_with_two_parents() {
    let (err, msg) = fail("two_parents.urdf", "base", "tool");
    assert!(
        matches!(&err, ModelError::MultipleParents { link, joints }
            if link == "fore" && joints.contains(&"elbow".to_string()) && joints.contains(&"elbow_twin".to_string())),
        "{err:?}"
    );
    assert_names(&msg, &["'fore'", "elbow", "elbow_twin"]);
}

#[test]
fn kinematic_loop() {
    let (err, msg) = fail("kinematic_loop.urdf", "base", "tool");
    let on_loop = ["loop_a", "loop_b", "loop_c"];
    assert!(
        matches!(&err, ModelError::KinematicLoop { link } if on_loop.contains(&link.as_str())),
        "{err:?}"
    );
    assert!(on_loop.iter().any(|l| msg.contains(l)), "{msg}");
}

#[test]
fn joint_referring_to_missing_link() {
    let (err, msg) = fail("unknown_link.urdf", "base", "tool");
    assert!(
        matches!(&err, ModelError::UnknownLink { joint, role: "child", link }
            if joint == "elbow" && link == "ghost_link"),
        "{err:?}"
    );
    assert_names(&msg, &["'elbow'", "'ghost_link'"]);
}

#[test]
fn base_equal_to_tip_has_no_moving_joint() {
    let (err, msg) = fail("valid_arm.urdf", "upper", "upper");
    assert!(
        matches!(&err, ModelError::NoMovingJoint { base, tip } if base == "upper" && tip == "upper"),
        "{err:?}"
    );
    assert_names(&msg, &["'upper'"]);
    // Only a fixed joint between base and tip: no moving joint either.
    let (err, _) = fail("valid_arm.urdf", "fore", "tool");
    assert!(
        matches!(&err, ModelError::NoMovingJoint { base, tip } if base == "fore" && tip == "tool"),
        "{err:?}"
    );
}

#[test]
fn unknown_builtin_robot() {
    let err = RobotModel::builtin("ur5e").unwrap_err();
    assert!(
        matches!(&err, ModelError::UnknownRobot { name, known }
            if name == "ur5e" && known.iter().any(|k| k == "panda")),
        "{err:?}"
    );
    assert_names(&err.to_string(), &["'ur5e'", "panda", "aubo_i3", "vs6556"]);
}

#[test]
fn non_finite_tool_offset_is_refused() {
    let m = load("valid_arm.urdf", "base", "tool").unwrap();
    let tcp = Isometry3::from_parts(
        Translation3::new(0.0, f64::NAN, 0.1),
        UnitQuaternion::identity(),
    );
    assert!(matches!(m.with_tcp(&tcp), Err(ModelError::ToolNotFinite)));
}

#[test]
fn continuous_joint_has_infinite_limits() {
    let m = load("continuous_prismatic.urdf", "base", "tool").unwrap();
    assert_eq!(m.joint_names, ["turn", "slide"]);
    assert_eq!(m.kinds, [JointKind::Continuous, JointKind::Prismatic]);
    let turn = &m.limits[0];
    assert_eq!(turn.lower, f64::NEG_INFINITY);
    assert_eq!(turn.upper, f64::INFINITY);
    assert_eq!(turn.velocity, Some(2.0));
    assert!(turn.contains(1e6) && turn.contains(-1e6));
    // Mid-range of an unlimited joint is 0; the prismatic range is as written.
    assert_eq!(m.mid_configuration(), [0.0, 0.1]);
    assert_eq!((m.limits[1].lower, m.limits[1].upper), (-0.2, 0.4));
    assert!(m.within_limits(&[100.0, 0.4]));
    assert!(!m.within_limits(&[0.0, 0.41]));
}

#[test]
fn prismatic_joint_moves_along_its_axis() {
    // By hand from continuous_prismatic.urdf, q = (theta, s):
    //   base_T_tool = T(0,0,0.5) Rz(theta) T(0.1,0.2,0.3) Rz(pi/2) T(0,s,0) T(0,0,0.05)
    //   position    = (0,0,0.5) + Rz(theta) (0.1 - s, 0.2, 0.35)   [Rz(pi/2) maps +y to -x]
    //   rotation    = Rz(theta + pi/2)
    // so the slide moves the tool along -x of the base at theta = 0 and along -y at theta = pi/2.
    let m = load("continuous_prismatic.urdf", "base", "tool").unwrap();
    let mut d = Data::new(&m);
    let expected = |theta: f64, s: f64| {
        let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta);
        (
            Vector3::new(0.0, 0.0, 0.5) + rz * Vector3::new(0.1 - s, 0.2, 0.35),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta + FRAC_PI_2),
        )
    };
    // Exact-arithmetic results; 1e-14 allows the rounding of a few products of O(1) numbers.
    let tol = 1e-14;
    for (theta, s) in [
        (0.0, 0.0),
        (0.0, 0.3),
        (0.0, -0.2),
        (FRAC_PI_2, 0.25),
        (7.0, 0.1),
    ] {
        let tcp = forward_kinematics(&m, &mut d, &[theta, s])
            .unwrap()
            .to_pose();
        let (p, r) = expected(theta, s);
        assert!(
            (tcp.translation.vector - p).norm() < tol,
            "q=({theta},{s}): {} vs {p}",
            tcp.translation.vector
        );
        assert!(tcp.rotation.angle_to(&r) < tol, "q=({theta},{s})");
        let carriage = base_T_link(&m, &mut d, &[theta, s], "carriage").unwrap();
        let p_carriage = p - r * Vector3::new(0.0, 0.0, 0.05);
        assert!((carriage.translation.vector - p_carriage).norm() < tol);
    }
    // Moving the slide by ds moves the tool by ds along the axis (0,1,0) of the slide's parent
    // frame rotated by Rz(theta + pi/2): at theta = 0 that is exactly -x.
    let a = forward_kinematics(&m, &mut d, &[0.0, -0.1]).unwrap().t;
    let b = forward_kinematics(&m, &mut d, &[0.0, 0.35]).unwrap().t;
    assert!(
        (b - a - Vector3::new(-0.45, 0.0, 0.0)).norm() < tol,
        "{}",
        b - a
    );
    // The Jacobian column of a prismatic joint is its axis in base axes with no angular part.
    jacobian(&m, &mut d, &[FRAC_PI_2, 0.1]).unwrap();
    let col = d.jacobian_columns()[1];
    assert!(
        (col - nalgebra::Vector6::new(0.0, -1.0, 0.0, 0.0, 0.0, 0.0)).norm() < tol,
        "{col}"
    );
    // The continuous joint about base z at the origin axis: v = z x (p - 0), w = z.
    let p = d.base_T_tcp().translation.vector;
    let col = d.jacobian_columns()[0];
    let v = Vector3::z().cross(&p);
    assert!(
        (col - nalgebra::Vector6::new(v.x, v.y, v.z, 0.0, 0.0, 1.0)).norm() < tol,
        "{col}"
    );
}
