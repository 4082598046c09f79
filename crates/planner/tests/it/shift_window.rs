//! Guards: shifting a problem's window in place by `c` intervals gives
//! exactly the problem rebuilt from the unbounded reference at the new
//! start (contacts, reference states and inputs), keeps every size the
//! solver's workspace depends on, and a rejected shift changes nothing.

use nalgebra::Vector3;
use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::point;
use sbcd_ocp::SbcdProblem;
use sbcd_solver::Problem;

fn walk() -> (SbcdProblem, sbcd_reference::UnboundedReference) {
    let (task, robot) = (Task::seed_walk(6), RobotFile::seed_biped());
    let reference = task.unbounded_reference(&robot).unwrap();
    let problem = SbcdProblem::new(task.instantiate(&robot).unwrap()).unwrap();
    (problem, reference)
}

fn assert_same_window(a: &SbcdProblem, b: &SbcdProblem, what: &str) {
    let (a, b) = (a.definition(), b.definition());
    assert_eq!(a.contacts, b.contacts, "{what}: contacts");
    for (k, (x, y)) in a
        .reference_states
        .iter()
        .zip(&b.reference_states)
        .enumerate()
    {
        assert!((x - y).amax() < 1e-12, "{what}: reference state {k}");
    }
    for (k, (x, y)) in a
        .reference_inputs
        .iter()
        .zip(&b.reference_inputs)
        .enumerate()
    {
        assert!((x - y).amax() < 1e-12, "{what}: reference input {k}");
    }
}

#[test]
fn shifting_equals_rebuilding_at_the_new_start() {
    let (mut shifted, reference) = walk();
    let horizon = shifted.horizon();
    let rows: Vec<usize> = (0..=horizon).map(|k| shifted.num_constraints(k)).collect();
    shifted.rewrite_window(0, &reference).unwrap();
    let mut start = 0;
    for count in [1, 1, 3, 2, 1, horizon, 1] {
        start += count;
        shifted.shift_window(count, start, &reference).unwrap();
        let (mut rebuilt, _) = walk();
        rebuilt.rewrite_window(start, &reference).unwrap();
        assert_same_window(&shifted, &rebuilt, &format!("start {start}"));
        assert_eq!(shifted.horizon(), horizon);
        let now: Vec<usize> = (0..=horizon).map(|k| shifted.num_constraints(k)).collect();
        assert_eq!(now, rows, "constraint rows per knot must not change");
    }
}

#[test]
fn a_window_from_generate_becomes_unbounded_after_a_shift() {
    // `generate` ends the walk at rest; the first shift rewrites the old
    // terminal knot, so the result no longer depends on where it came from.
    let (mut from_generate, reference) = walk();
    from_generate.shift_window(1, 1, &reference).unwrap();
    let (mut rebuilt, _) = walk();
    rebuilt.rewrite_window(1, &reference).unwrap();
    assert_same_window(&from_generate, &rebuilt, "after one shift");
}

#[test]
fn anchoring_the_reference_time_offsets_every_knot() {
    let (mut p, reference) = walk();
    p.rewrite_window(3, &reference).unwrap();
    p.anchor_reference_time(10.5);
    for (k, x) in p.definition().reference_states.iter().enumerate() {
        assert!(
            (x[point::TIME] - (10.5 + k as f64)).abs() < 1e-12,
            "knot {k}"
        );
    }
}

#[test]
fn rejected_shifts_change_nothing() {
    let (mut p, reference) = walk();
    let before = p.definition().clone();
    let horizon = p.horizon();
    let e = p.shift_window(horizon + 1, 1, &reference).unwrap_err();
    assert!(e.field.contains("count"), "{e}");
    // A reference with another number of ends.
    let standing = |n_ends: usize, surface: usize| sbcd_reference::ReferenceSpec {
        phases: vec![sbcd_reference::Phase {
            duration: 1.0,
            intervals: 1,
            contacts: vec![Some(surface); n_ends],
            landing: vec![None; n_ends],
            com: None,
            base: None,
        }],
        cycle: Some(sbcd_reference::Cycle {
            from: 0,
            stride: Vector3::zeros(),
        }),
        phase_count: 1,
        com_height: 0.72,
        end_positions: vec![Vector3::zeros(); n_ends],
        support: vec![true; n_ends],
        cmp_offsets: vec![Vector3::zeros(); n_ends],
        gravity: 9.81,
    };
    let still = sbcd_reference::UnboundedReference::new(&standing(3, 0)).unwrap();
    assert!(p.shift_window(1, 1, &still).is_err());
    // A reference on a surface the problem does not have.
    let far = sbcd_reference::UnboundedReference::new(&standing(2, 4)).unwrap();
    let e = p.shift_window(1, 1, &far).unwrap_err();
    assert!(e.reason.contains("unknown surface"), "{e}");
    // A bad initial state.
    let mut x = before.initial_state.clone();
    x[point::BASE] = 2.0;
    assert!(p.set_initial_state(x.as_slice()).is_err());
    assert!(p.set_initial_state(&x.as_slice()[..5]).is_err());
    x[point::BASE] = f64::NAN;
    assert!(p.set_initial_state(x.as_slice()).is_err());
    let after = p.definition();
    assert_eq!(after.contacts, before.contacts);
    assert_eq!(after.reference_states, before.reference_states);
    assert_eq!(after.reference_inputs, before.reference_inputs);
    assert_eq!(after.initial_state, before.initial_state);
}
