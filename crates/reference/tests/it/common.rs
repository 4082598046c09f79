//! The seed's walk and still references as phase lists (test data).

use nalgebra::Vector3;
use sbcd_reference::{Cycle, Phase, ReferenceSpec};

/// A phase of one interval of 1 s with the given contacts and landing spots.
pub fn phase(contacts: [Option<usize>; 2], landing: [Option<Vector3<f64>>; 2]) -> Phase {
    Phase {
        duration: 1.0,
        intervals: 1,
        contacts: contacts.to_vec(),
        landing: landing.to_vec(),
        com: None,
        base: None,
    }
}

/// The seed's walk: feet at y = ∓0.14, swings landing `d` ahead of the
/// stance foot, `2 steps` phases.
pub fn walk(steps: usize, d: f64) -> ReferenceSpec {
    let (on, none) = (Some(0), None);
    let left = |x: f64| Some(Vector3::new(x, 0.14, 0.0));
    let right = |x: f64| Some(Vector3::new(x, -0.14, 0.0));
    ReferenceSpec {
        phases: vec![
            phase([on, on], [None, None]),
            phase([on, none], [None, left(d)]),
            phase([on, on], [None, None]),
            phase([none, on], [right(2.0 * d), None]),
            phase([on, on], [None, None]),
            phase([on, none], [None, left(3.0 * d)]),
        ],
        cycle: Some(Cycle {
            from: 2,
            stride: Vector3::new(2.0 * d, 0.0, 0.0),
        }),
        phase_count: 2 * steps,
        com_height: 0.72,
        end_positions: vec![Vector3::new(0.0, -0.14, 0.0), Vector3::new(0.0, 0.14, 0.0)],
        support: vec![true, true],
        cmp_offsets: vec![Vector3::zeros(); 2],
        gravity: 9.81,
    }
}

/// The seed's still task: both feet down for `intervals` phases.
pub fn still(intervals: usize) -> ReferenceSpec {
    let mut s = walk(1, 0.0);
    s.phases = vec![phase([Some(0), Some(0)], [None, None])];
    s.cycle = Some(Cycle {
        from: 0,
        stride: Vector3::zeros(),
    });
    s.phase_count = intervals;
    s
}
