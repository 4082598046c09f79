//! Guards: the seed's walk and still, written as phases, give the
//! references of docs/problem.md, section 7 (contact pattern, landing spots,
//! CoM sway toward the stance foot, stiffness by pseudo-inverse, velocities
//! by differences, time stamps).

use crate::common::{still, walk};
use nalgebra::Vector3;
use sbcd_model::layout::{InputView, StateView};
use sbcd_reference::generate;

#[test]
fn walk_contact_pattern_and_footholds() {
    let r = generate(&walk(12, 0.2)).unwrap();
    assert_eq!(r.contacts.len(), 24);
    assert_eq!(r.states.len(), 25);
    assert_eq!(r.inputs.len(), 24);
    for k in 0..24 {
        let row = &r.contacts.rows[k];
        match k % 4 {
            1 => assert_eq!(row, &vec![Some(0), None], "k = {k}: right stance"),
            3 => assert_eq!(row, &vec![None, Some(0)], "k = {k}: left stance"),
            _ => assert_eq!(row, &vec![Some(0), Some(0)], "k = {k}: double support"),
        }
    }
    let x = |k: usize| StateView::new(r.states[k].as_slice());
    // The first swing moves the left foot 0.2 m, every later swing 0.4 m.
    assert!((x(2).end_position(1).x - 0.2).abs() < 1e-12);
    assert!((x(4).end_position(0).x - 0.4).abs() < 1e-12);
    assert!((x(6).end_position(1).x - 0.6).abs() < 1e-12);
    assert!((x(24).end_position(0).x - 2.4).abs() < 1e-12);
    assert!((x(24).end_position(1).x - 2.2).abs() < 1e-12);
    // Lateral positions and heights never change.
    for k in 0..=24 {
        assert!((x(k).end_position(0).y + 0.14).abs() < 1e-12);
        assert!((x(k).end_position(1).y - 0.14).abs() < 1e-12);
        assert!(x(k).end_position(0).z.abs() < 1e-12);
        assert!((x(k).time() - k as f64).abs() < 1e-12);
    }
}

#[test]
fn walk_com_sways_toward_the_stance_foot() {
    let r = generate(&walk(12, 0.2)).unwrap();
    let com = |k: usize| StateView::new(r.states[k].as_slice()).com();
    assert!((com(0) - Vector3::new(0.0, 0.0, 0.72)).norm() < 1e-12);
    // Knot 1 starts the right stance: the CoM is over the right foot.
    assert!((com(1) - Vector3::new(0.0, -0.14, 0.72)).norm() < 1e-12);
    assert!((com(2) - Vector3::new(0.1, 0.0, 0.72)).norm() < 1e-12);
    assert!((com(3) - Vector3::new(0.2, 0.14, 0.72)).norm() < 1e-12);
    // At knot N the reference is the mean of all ends.
    assert!((com(24) - Vector3::new(2.3, 0.0, 0.72)).norm() < 1e-12);
    // Velocities are differences over τ^ref, zero at N.
    for k in 0..24 {
        let v = StateView::new(r.states[k].as_slice()).com_velocity();
        assert!((v - (com(k + 1) - com(k))).norm() < 1e-12);
    }
    assert!(
        StateView::new(r.states[24].as_slice())
            .com_velocity()
            .norm()
            < 1e-15
    );
    // The initial state is the reference at rest.
    assert!(
        StateView::new(r.initial_state().as_slice())
            .com_velocity()
            .norm()
            < 1e-15
    );
}

#[test]
fn stiffness_reference_balances_gravity() {
    let r = generate(&walk(2, 0.2)).unwrap();
    // Double support, symmetric: 2 s · 0.72 = 9.81.
    let u0 = InputView::new(r.inputs[0].as_slice());
    let s: f64 = 9.81 / (2.0 * 0.72);
    assert!((u0.stiffness(0) - s.sqrt()).abs() < 1e-12);
    assert!((u0.stiffness(1) - s.sqrt()).abs() < 1e-12);
    // Single support over the right foot: s · 0.72 = 9.81; the swing foot 0.
    let u1 = InputView::new(r.inputs[1].as_slice());
    assert!((u1.stiffness(0) - (9.81f64 / 0.72).sqrt()).abs() < 1e-12);
    assert!(u1.stiffness(1).abs() < 1e-15);
    // The swing foot's reference velocity carries it to its landing spot.
    assert!((u1.end_velocity(1) - Vector3::new(0.2, 0.0, 0.0)).norm() < 1e-12);
    assert!(u1.end_velocity(0).norm() < 1e-15);
    assert!((u1.duration() - 1.0).abs() < 1e-15);
}

#[test]
fn still_holds_the_initial_configuration() {
    let r = generate(&still(4)).unwrap();
    assert_eq!(r.contacts.len(), 4);
    for k in 0..=4 {
        let x = StateView::new(r.states[k].as_slice());
        assert!((x.com() - Vector3::new(0.0, 0.0, 0.72)).norm() < 1e-12);
        assert!(x.com_velocity().norm() < 1e-15);
    }
    for u in &r.inputs {
        let u = InputView::new(u.as_slice());
        assert!(u.end_velocity(0).norm() < 1e-15 && u.end_velocity(1).norm() < 1e-15);
    }
}

#[test]
fn every_phase_needs_one_entry_per_end_and_a_positive_duration() {
    let mut s = walk(2, 0.2);
    s.end_positions.push(Vector3::zeros());
    s.support.push(true);
    s.cmp_offsets.push(Vector3::zeros());
    let e = generate(&s).unwrap_err().to_string();
    assert!(e.contains("phases[0].contacts"), "{e}");
    let mut s = still(4);
    s.phases[0].duration = 0.0;
    let e = generate(&s).unwrap_err().to_string();
    assert!(e.contains("phases[0].duration") && e.contains('0'), "{e}");
}
