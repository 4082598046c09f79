//! Guards: the solver is insensitive to the robot's scale: the seed walk
//! with a 1 kg and a 100 kg robot (inertia in proportion) converges in about
//! as many iterations as with the seed's 10 kg (at most twice as many).

use sbcd_io::task::{RobotFile, Task};
use sbcd_ocp::SbcdProblem;
use sbcd_solver::{NoObserver, Solver, Status};

fn iterations(mass: f64) -> usize {
    let mut robot = RobotFile::seed_biped();
    let scale = mass / robot.mass;
    robot.mass = mass;
    for row in &mut robot.inertia {
        for v in row.iter_mut() {
            *v *= scale;
        }
    }
    let problem = SbcdProblem::new(Task::seed_walk(12).instantiate(&robot).unwrap()).unwrap();
    let (states, inputs) = problem.reference_guess();
    let mut solver = Solver::new(&problem, problem.solver_settings()).unwrap();
    let report = solver
        .solve(&problem, &states, &inputs, &mut NoObserver)
        .unwrap();
    assert_eq!(report.status, Status::Converged, "mass {mass} kg");
    report.iterations
}

#[test]
fn light_and_heavy_robots_converge_like_the_seed() {
    let seed = iterations(10.0);
    for mass in [1.0, 100.0] {
        let n = iterations(mass);
        assert!(
            n <= 2 * seed,
            "{mass} kg: {n} iterations against {seed} at 10 kg"
        );
    }
}
