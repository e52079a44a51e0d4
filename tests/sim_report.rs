//! `pickcell sim`'s report and the simulated cell behind it: the kinematic arm seals suction
//! cups.

use pickcell::cell::Cell;
use pickcell::sim::{run_episode, ArmKind, EpisodeReport, EpisodeSettings};

/// The ideal arm with the DENSO cell's suction cup: seals must hold (they all broke with
/// "pull 1387 N" when the cup's joint pulled against a kinematic flange with no velocity).
#[test]
fn the_kinematic_arm_seals_and_places_on_the_denso_cell() {
    let cell = Cell::resolve("denso_vs6556_usb_packs").expect("built-in cell");
    let mut s = EpisodeSettings::new(3, 2);
    s.arm = ArmKind::Kinematic;
    s.grasp.hold_time = 0.5;
    let r: EpisodeReport = run_episode(&cell, &s).expect("episode runs");
    eprintln!(
        "placed {}/{} in {} attempts, failures {:?}",
        r.placed, r.objects, r.attempts, r.failures_by_cause
    );
    for t in &r.attempts_detail {
        assert!(
            !t.detail.contains("seal broke"),
            "attempt {}: {}",
            t.attempt,
            t.detail
        );
    }
    assert!(r.placed >= 1, "nothing placed: {:?}", r.failures_by_cause);
    assert_eq!(r.collisions, 0, "{:?}", r.collision_events);
}
