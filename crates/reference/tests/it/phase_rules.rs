//! Guards: the generic rules of a reference from phases: a phase of n
//! intervals splits its duration evenly; an end in the air moves linearly in
//! time to its landing spot over several intervals; a flight's CoM follows
//! the ballistic parabola between its neighbours; waypoints override the
//! rule; base angles interpolate; hands do not set the CoM height.

use nalgebra::Vector3;
use sbcd_model::layout::{InputView, StateView};
use sbcd_reference::{BaseAngles, Cycle, Phase, ReferenceSpec, generate};

const G: f64 = 9.81;

fn spec(phases: Vec<Phase>) -> ReferenceSpec {
    ReferenceSpec {
        phases,
        cycle: None,
        phase_count: 0,
        com_height: 0.7,
        end_positions: vec![Vector3::new(0.0, -0.1, 0.0), Vector3::new(0.0, 0.1, 0.0)],
        support: vec![true, true],
        cmp_offsets: vec![Vector3::zeros(); 2],
        gravity: G,
    }
}

fn phase(duration: f64, intervals: usize, contacts: [Option<usize>; 2]) -> Phase {
    Phase {
        duration,
        intervals,
        contacts: contacts.to_vec(),
        landing: vec![None, None],
        com: None,
        base: None,
    }
}

fn finite(mut s: ReferenceSpec) -> ReferenceSpec {
    s.phase_count = s.phases.len();
    s
}

#[test]
fn a_jump_splits_phases_moves_ends_linearly_and_flies_ballistically() {
    let (on, air) = (Some(0), None);
    let mut flight = phase(0.6, 3, [air, air]);
    flight.landing = vec![
        Some(Vector3::new(1.0, -0.1, 0.0)),
        Some(Vector3::new(1.0, 0.1, 0.0)),
    ];
    let s = finite(spec(vec![
        phase(1.0, 2, [on, on]),
        flight,
        phase(1.0, 1, [on, on]),
    ]));
    let r = generate(&s).unwrap();
    assert_eq!(r.contacts.len(), 6);
    let x = |k: usize| StateView::new(r.states[k].as_slice());
    let u = |k: usize| InputView::new(r.inputs[k].as_slice());
    // Durations: 0.5, 0.5, then the flight in three of 0.2.
    for (k, tau) in [0.5, 0.5, 0.2, 0.2, 0.2, 1.0].iter().enumerate() {
        assert!((u(k).duration() - tau).abs() < 1e-15, "interval {k}");
    }
    // The feet fly from x = 0 to 1 linearly in time.
    for (k, expected) in [(2, 0.0), (3, 1.0 / 3.0), (4, 2.0 / 3.0), (5, 1.0), (6, 1.0)] {
        assert!(
            (x(k).end_position(0).x - expected).abs() < 1e-12,
            "knot {k}"
        );
    }
    // The CoM: from the take-off knot (2, over the feet at 0) to the landing
    // knot (5, over the feet at 1), linear across and ballistic up.
    for k in 3..5 {
        let t = 0.2 * (k - 2) as f64;
        let c = x(k).com();
        assert!((c.x - t / 0.6).abs() < 1e-12, "knot {k}: x {}", c.x);
        assert!(
            (c.z - (0.7 + 0.5 * G * t * (0.6 - t))).abs() < 1e-12,
            "knot {k}: z {}",
            c.z
        );
    }
    // No stiffness in the air.
    assert!(u(3).stiffness(0) == 0.0 && u(3).stiffness(1) == 0.0);
}

#[test]
fn waypoints_and_base_angles_override_the_rules() {
    let on = Some(0);
    let mut p = phase(1.0, 2, [on, on]);
    p.com = Some(Vector3::new(0.3, 0.0, 0.9));
    p.base = Some(BaseAngles {
        yaw: std::f64::consts::FRAC_PI_2,
        pitch: 0.0,
    });
    let r = generate(&finite(spec(vec![p, phase(1.0, 1, [on, on])]))).unwrap();
    let x = |k: usize| StateView::new(r.states[k].as_slice());
    assert!((x(2).com() - Vector3::new(0.3, 0.0, 0.9)).norm() < 1e-12);
    // Yaw π/2 at knot 2, π/4 half-way there, held after.
    let yaw = |k: usize| x(k).base().euler_angles().2;
    assert!((yaw(1) - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
    assert!((yaw(2) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert!((yaw(3) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
}

#[test]
fn hands_do_not_set_the_com_height() {
    let mut s = finite(spec(vec![phase(1.0, 1, [Some(0), Some(1)])]));
    s.end_positions[1] = Vector3::new(0.2, 0.3, 0.5);
    s.support = vec![true, false];
    s.cmp_offsets = vec![Vector3::zeros(); 2];
    let r = generate(&s).unwrap();
    let c = StateView::new(r.states[0].as_slice()).com();
    // Over the foot (at 0), not over the foot-hand mean.
    assert!((c - Vector3::new(0.0, -0.1, 0.7)).norm() < 1e-12, "{c:?}");
}

#[test]
fn a_cycle_fills_the_phase_count_and_shifts_its_spots() {
    let on = Some(0);
    let mut step = phase(1.0, 1, [on, None]);
    step.landing = vec![None, Some(Vector3::new(0.5, 0.1, 0.0))];
    let mut s = spec(vec![phase(1.0, 1, [on, on]), step]);
    s.cycle = Some(Cycle {
        from: 1,
        stride: Vector3::new(0.5, 0.0, 0.0),
    });
    s.phase_count = 4;
    let r = generate(&s).unwrap();
    assert_eq!(r.contacts.len(), 4);
    let x = |k: usize| StateView::new(r.states[k].as_slice());
    for k in 2..=4 {
        assert!(
            (x(k).end_position(1).x - 0.5 * (k - 1) as f64).abs() < 1e-12,
            "knot {k}"
        );
    }
    // Without a cycle, more phases than listed are an error naming the field.
    s.cycle = None;
    let e = generate(&s).unwrap_err().to_string();
    assert!(e.contains("phase_count") && e.contains('4'), "{e}");
}
