//! Guards: the unbounded walk and still references agree with `generate`
//! on every interval and every knot but the last two of a finite window
//! (where `generate` brings the walk to rest), at any window start, and the
//! walk's footholds keep advancing by one step length per swing for ever.

use crate::common::{still, walk};
use nalgebra::Vector3;
use sbcd_model::layout::StateView;
use sbcd_reference::{UnboundedReference, generate};

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn unbounded_walk_matches_generate_inside_the_window() {
    for steps in [1, 2, 5, 12] {
        let s = walk(steps, 0.2);
        let finite = generate(&s).unwrap();
        let unbounded = UnboundedReference::new(&s).unwrap();
        let window = unbounded.window(0, 2 * steps);
        assert_eq!(window.contacts, finite.contacts, "steps = {steps}");
        for k in 0..2 * steps {
            let e = max_abs_diff(window.inputs[k].as_slice(), finite.inputs[k].as_slice());
            assert!(e < 1e-12, "steps = {steps}, input {k}: {e}");
        }
        for k in 0..2 * steps - 1 {
            let e = max_abs_diff(window.states[k].as_slice(), finite.states[k].as_slice());
            assert!(e < 1e-12, "steps = {steps}, state {k}: {e}");
        }
    }
}

#[test]
fn a_window_anywhere_is_the_finite_walk_from_there() {
    // A window starting at global interval j0 equals the long finite walk's
    // intervals j0 … j0 + N − 1.
    let s = walk(40, 0.2);
    let finite = generate(&s).unwrap();
    let unbounded = UnboundedReference::new(&s).unwrap();
    for j0 in [1, 2, 3, 7, 30] {
        let window = unbounded.window(j0, 24);
        for k in 0..24 {
            assert_eq!(window.contacts.rows[k], finite.contacts.rows[j0 + k]);
            let e = max_abs_diff(
                window.inputs[k].as_slice(),
                finite.inputs[j0 + k].as_slice(),
            );
            assert!(e < 1e-12, "j0 = {j0}, input {k}: {e}");
            let e = max_abs_diff(
                window.states[k].as_slice(),
                finite.states[j0 + k].as_slice(),
            );
            assert!(e < 1e-12, "j0 = {j0}, state {k}: {e}");
        }
    }
}

#[test]
fn the_walk_goes_on_for_ever() {
    let d = 0.2;
    let unbounded = UnboundedReference::new(&walk(1, d)).unwrap();
    let mut x = vec![0.0; unbounded.layout().nx()];
    // Far beyond any task's horizon: swing s lands at s d.
    for period in [100usize, 10_000] {
        let j = 4 * period;
        unbounded.write_state(j, &mut x);
        let s = StateView::new(&x);
        // Knot 4p: 2p swings done, right foot last at 2p d, left at (2p − 1) d.
        assert!((s.end_position(0).x - (2 * period) as f64 * d).abs() < 1e-9);
        assert!((s.end_position(1).x - (2 * period - 1) as f64 * d).abs() < 1e-9);
        assert!((s.time() - j as f64).abs() < 1e-9);
        // Interval 4p is double support: the CoM reference is between the feet.
        assert!((s.com().x - (2 * period) as f64 * d + 0.5 * d).abs() < 1e-9);
        assert!(s.com().y.abs() < 1e-12);
        assert_eq!(unbounded.surface(j + 1, 1), None);
        assert_eq!(unbounded.surface(j + 3, 0), None);
    }
}

#[test]
fn unbounded_still_matches_generate() {
    let s = still(4);
    let finite = generate(&s).unwrap();
    let window = UnboundedReference::new(&s).unwrap().window(0, 4);
    assert_eq!(window.contacts, finite.contacts);
    for k in 0..4 {
        assert!(max_abs_diff(window.inputs[k].as_slice(), finite.inputs[k].as_slice()) < 1e-12);
    }
    for k in 0..=4 {
        assert!(max_abs_diff(window.states[k].as_slice(), finite.states[k].as_slice()) < 1e-12);
    }
}

#[test]
fn bad_specs_are_rejected_like_generate() {
    let mut s = walk(2, 0.2);
    s.end_positions.push(Vector3::zeros());
    s.support.push(true);
    s.cmp_offsets.push(Vector3::zeros());
    assert!(UnboundedReference::new(&s).is_err());
    let mut s = still(4);
    s.phases[0].duration = -1.0;
    let e = UnboundedReference::new(&s).unwrap_err().to_string();
    assert!(e.contains("phases[0].duration"), "{e}");
    // Without a cycle there is no reference without end.
    let mut s = walk(2, 0.2);
    s.cycle = None;
    s.phase_count = 4;
    let e = UnboundedReference::new(&s).unwrap_err().to_string();
    assert!(e.contains("cycle"), "{e}");
    // A cycle whose ends do not come back shifted by the stride is refused.
    let mut s = walk(2, 0.2);
    s.cycle.as_mut().unwrap().stride.x = 0.3;
    let e = UnboundedReference::new(&s).unwrap_err().to_string();
    assert!(e.contains("cycle.stride"), "{e}");
}
