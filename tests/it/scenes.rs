//! Guards: every shipped scene converges from its default guess to a plan
//! whose physics holds: in flight no force and the CoM falling at g; in
//! contact every force inside its friction cone and centre-of-pressure
//! bounds, every end on its surface within 1 mm and inside its extent; the
//! CoM's displacement, and the base's yaw or pitch turn where the scene
//! turns, within 5 % of the scene's goal (its reference); and the momentum change over each phase
//! equal to the impulse of the forces minus gravity, integrated here by
//! Gauss-Legendre quadrature of the closed-form CoM, to 1e-6.

use std::path::PathBuf;

use nalgebra::{DVector, UnitQuaternion, Vector3};
use sbcd_io::task::Task;
use sbcd_model::layout::{InputView, StateView};
use sbcd_ocp::SbcdProblem;
use sbcd_solver::{NoObserver, Problem, Solver, Status};

/// Tolerance of the force rows, relative to the robot's weight.
const FORCE_TOLERANCE: f64 = 1e-6;

fn solve(scene: &str) -> (SbcdProblem, Vec<DVector<f64>>, Vec<DVector<f64>>) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data/tasks")
        .join(format!("{scene}.json"));
    let (task, robot) = Task::load(&path).unwrap();
    let problem = SbcdProblem::new(task.instantiate(&robot).unwrap()).unwrap();
    let (states, inputs) = problem.reference_guess();
    let mut solver = Solver::new(&problem, problem.solver_settings()).unwrap();
    let report = solver
        .solve(&problem, &states, &inputs, &mut NoObserver)
        .unwrap();
    assert_eq!(
        report.status,
        Status::Converged,
        "{scene}: {} after {} iterations",
        report.status,
        report.iterations
    );
    (problem, solver.states().to_vec(), solver.inputs().to_vec())
}

/// 16-point Gauss-Legendre nodes and weights on [0, 1].
fn gauss_legendre() -> [(f64, f64); 16] {
    // Nodes x_i and weights w_i on [−1, 1], by Newton on P_16.
    let n = 16;
    let mut out = [(0.0, 0.0); 16];
    for (i, slot) in out.iter_mut().enumerate() {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut derivative = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            derivative = n as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / derivative;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        let w = 2.0 / ((1.0 - x * x) * derivative * derivative);
        *slot = (0.5 * (x + 1.0), 0.5 * w);
    }
    out
}

/// Checks the plan's physics (see the module docs).
fn check_physics(scene: &str, problem: &SbcdProblem, xs: &[DVector<f64>], us: &[DVector<f64>]) {
    let d = problem.definition();
    let (mass, gravity) = (d.robot.mass, d.robot.gravity);
    let weight = mass * gravity;
    let model = problem.model();
    let frames = problem.surface_frames();
    let figures = problem.evaluate(xs, us);
    let quadrature = gauss_legendre();
    for k in 0..problem.horizon() {
        let (x, u) = (xs[k].as_slice(), us[k].as_slice());
        let wrenches = &figures.wrenches[k];
        let contacts = &d.contacts.rows[k];
        if contacts.iter().all(Option::is_none) {
            let force: f64 = wrenches.iter().map(|w| w.force.norm()).sum();
            assert!(
                force <= 1e-4 * weight,
                "{scene}: flight interval {k} carries {force:e} N"
            );
            let a = model.aggregates(x, u).com_acceleration;
            assert!(
                (a + Vector3::new(0.0, 0.0, gravity)).norm() <= 1e-4 * gravity,
                "{scene}: flight interval {k}: CoM acceleration {a:?}"
            );
        }
        for (l, surface) in contacts.iter().enumerate() {
            let Some(s) = *surface else { continue };
            let frame = &frames[s];
            let (f, eta) = (
                frame.transpose() * wrenches[l].force,
                frame.transpose() * wrenches[l].moment,
            );
            let limits = &d.ends[l];
            let tol = FORCE_TOLERANCE * weight;
            let at = format!("{scene}: interval {k}, end {l}");
            assert!(
                d.limits.friction * f.z - f.xy().norm() >= -tol,
                "{at}: force {f:?} outside the friction cone"
            );
            assert!(
                eta.x >= limits.cop_y[0] * f.z - tol && eta.x <= limits.cop_y[1] * f.z + tol,
                "{at}: η_x {}",
                eta.x
            );
            assert!(
                -eta.y >= limits.cop_x[0] * f.z - tol && -eta.y <= limits.cop_x[1] * f.z + tol,
                "{at}: η_y {}",
                eta.y
            );
            assert!(
                eta.z.abs() <= d.limits.torsion * f.z + tol,
                "{at}: η_z {}",
                eta.z
            );
            let surface = &d.surfaces[s];
            for knot in [k, k + 1] {
                let p = StateView::new(xs[knot].as_slice()).end_position(l);
                assert!(
                    surface.distance(&p).abs() <= 1e-3,
                    "{at}: knot {knot} {:e} m off its surface",
                    surface.distance(&p)
                );
                if let Some(extent) = &surface.extent {
                    let q = p - surface.origin;
                    let local =
                        nalgebra::Vector2::new(frame.column(0).dot(&q), frame.column(1).dot(&q));
                    for i in 0..extent.vertices.len() {
                        let (normal, a) = extent.edge(i);
                        assert!(
                            normal.dot(&(local - a)) >= extent.margin - 1e-6,
                            "{at}: knot {knot} outside edge {i} of its surface"
                        );
                    }
                }
            }
        }
    }
    // Impulse over each run of intervals with the same contacts (a phase).
    let mut first = 0;
    while first < problem.horizon() {
        let mut last = first;
        while last + 1 < problem.horizon() && d.contacts.rows[last + 1] == d.contacts.rows[first] {
            last += 1;
        }
        let mut impulse = Vector3::zeros();
        let mut duration = 0.0;
        for k in first..=last {
            let (x, u) = (xs[k].as_slice(), us[k].as_slice());
            let (state, inputs) = (StateView::new(x), InputView::new(u));
            let tau = inputs.duration();
            duration += tau;
            for &(s, w) in &quadrature {
                let com = model.centroidal_at(x, u, s * tau).com;
                let mut force = Vector3::new(0.0, 0.0, -weight);
                for l in 0..problem.layout().n_ends {
                    let lambda = inputs.stiffness(l);
                    force += (com - state.end_position(l) - inputs.cmp_offset(l))
                        * (mass * lambda * lambda);
                }
                impulse += force * (w * tau);
            }
        }
        let dv = StateView::new(xs[last + 1].as_slice()).com_velocity()
            - StateView::new(xs[first].as_slice()).com_velocity();
        let error = (dv * mass - impulse).norm();
        assert!(
            error <= 1e-6 * weight * duration.max(1.0),
            "{scene}: intervals {first}..={last}: momentum change {:?} against impulse {:?}",
            (dv * mass).as_slice(),
            impulse.as_slice()
        );
        first = last + 1;
    }
    check_goal(scene, problem, xs, us);
}

/// The CoM's displacement and the base's turn against the reference's.
fn check_goal(scene: &str, problem: &SbcdProblem, xs: &[DVector<f64>], us: &[DVector<f64>]) {
    let d = problem.definition();
    let n = problem.horizon();
    let com = |x: &DVector<f64>| StateView::new(x.as_slice()).com();
    let planned = com(&xs[n]) - com(&xs[0]);
    let goal = com(&d.reference_states[n]) - com(&d.reference_states[0]);
    assert!(
        (planned - goal).norm() <= 0.05 * goal.norm().max(0.2),
        "{scene}: CoM moved {:?}, the goal is {:?}",
        planned.as_slice(),
        goal.as_slice()
    );
    // Turns: the base's rotation summed over every rotation sub-step,
    // against the reference's over its knots.
    let mut data = problem.model().create_data();
    let mut next = vec![0.0; problem.layout().nx()];
    let (mut yaw, mut pitch) = (0.0, 0.0);
    for k in 0..n {
        problem
            .model()
            .step(xs[k].as_slice(), us[k].as_slice(), &mut data, &mut next);
        let q = data.substep_orientations();
        for w in q.windows(2) {
            let (y, p) = turn(&w[0], &w[1]);
            yaw += y;
            pitch += p;
        }
    }
    let (mut yaw_ref, mut pitch_ref) = (0.0, 0.0);
    for k in 0..n {
        let base = |x: &DVector<f64>| StateView::new(x.as_slice()).base();
        let (y, p) = turn(
            &base(&d.reference_states[k]),
            &base(&d.reference_states[k + 1]),
        );
        yaw_ref += y;
        pitch_ref += p;
    }
    // A scene without a turn has no turn goal (the base sways freely).
    for (what, planned, goal) in [("yaw", yaw, yaw_ref), ("pitch", pitch, pitch_ref)] {
        if goal.abs() < 0.5 {
            continue;
        }
        assert!(
            (planned - goal).abs() <= 0.05 * goal.abs(),
            "{scene}: the base turned {planned:.3} rad in {what}, the goal is {goal:.3}"
        );
    }
}

/// The yaw and pitch increments from `a` to `b` (small rotations).
fn turn(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> (f64, f64) {
    let step = (b * a.inverse()).scaled_axis();
    // Pitch about the yawed y axis: the step's component along a's y.
    let y_axis = a * Vector3::y();
    (step.z, step.dot(&y_axis))
}

macro_rules! scene {
    ($test:ident, $file:literal) => {
        #[test]
        fn $test() {
            let (problem, xs, us) = solve($file);
            check_physics($file, &problem, &xs, &us);
        }
    };
}

scene!(walk_without_double_support, "walk-no-double-support");
scene!(run, "run");
scene!(long_jump, "long-jump");
scene!(trot, "trot");
scene!(stairs, "stairs");
scene!(gap_with_rail, "gap-with-rail");
scene!(gap_with_wall, "gap-with-wall");
scene!(turn_90, "turn-90");
scene!(pace, "pace");
scene!(gallop, "gallop");
scene!(backflip, "backflip");
