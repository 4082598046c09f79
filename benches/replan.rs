//! Cold solve time and warm replan latency of the seed's tasks.
//!
//! - `cold/still`, `cold/walk24`: a full solve from the reference guess
//!   (the problem's own settings) of the still task and the walk (N = 24).
//! - `replan/walk24`: steady walking in closed loop. Between samples (not
//!   timed) the plant (the SBCD ODE by RK4, `planner::plant`) applies the
//!   plan's first input for its duration; the timed part is one
//!   `Planner::replan` with the planner's defaults (10 iterations at most):
//!   shift, warm start, solve. Should the closed loop leave the nominal CoM
//!   height by more than 10 cm, the planner is rebuilt and solved cold
//!   (untimed), so every sample is a replan of a walking robot.
//!
//! `cargo bench --bench replan`

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::DVector;
use sbcd::io::task::{RobotFile, Task};
use sbcd::model::layout::{StateView, input};
use sbcd::ocp::SbcdProblem;
use sbcd::planner::plant::Plant;
use sbcd::planner::{Planner, PlannerSettings};
use sbcd::solver::{NoObserver, Solver};

fn cold(c: &mut Criterion) {
    let mut group = c.benchmark_group("cold");
    group.sample_size(10);
    for (name, task) in [
        ("still", Task::seed_still()),
        ("walk24", Task::seed_walk(12)),
    ] {
        let problem =
            SbcdProblem::new(task.instantiate(&RobotFile::seed_biped()).unwrap()).unwrap();
        let (xs, us) = problem.reference_guess();
        let mut solver = Solver::new(&problem, problem.solver_settings()).unwrap();
        group.bench_function(name, |b| {
            b.iter(|| {
                black_box(
                    solver
                        .solve(black_box(&problem), &xs, &us, &mut NoObserver)
                        .unwrap(),
                )
            })
        });
    }
    group.finish();
}

/// A walking robot: the planner and the simulated state.
struct Walking {
    planner: Planner,
    plant: Plant,
    x: DVector<f64>,
    next: DVector<f64>,
    u: DVector<f64>,
}

impl Walking {
    fn start() -> Self {
        let (task, robot) = (Task::seed_walk(12), RobotFile::seed_biped());
        let definition = task.instantiate(&robot).unwrap();
        let reference = task.unbounded_reference(&robot).unwrap();
        let mut planner = Planner::new(definition, reference, PlannerSettings::default()).unwrap();
        planner.solve_cold().unwrap();
        let d = planner.problem().definition();
        let plant = Plant::new(d.robot, d.params.epsilon, 2, 1e-3).unwrap();
        let x = d.initial_state.clone();
        let u = planner.input_now().clone();
        Self {
            next: x.clone(),
            x,
            u,
            planner,
            plant,
        }
    }

    /// Advances the plant one interval, then times one replan.
    fn replan(&mut self) -> Duration {
        self.u.copy_from(self.planner.input_now());
        self.plant.simulate_interval(
            self.x.as_slice(),
            self.u.as_slice(),
            None,
            self.next.as_mut_slice(),
        );
        self.x.copy_from(&self.next);
        let height = StateView::new(self.x.as_slice()).com().z;
        let nominal = self.planner.reference().com_height();
        if (height - nominal).abs().is_nan() || (height - nominal).abs() > 0.1 {
            *self = Self::start();
            return self.replan();
        }
        let start = Instant::now();
        let report = self
            .planner
            .replan(self.x.as_slice(), self.u[input::DURATION]);
        let elapsed = start.elapsed();
        match report {
            Ok(r) => {
                black_box(r);
                elapsed
            }
            Err(_) => {
                *self = Self::start();
                self.replan()
            }
        }
    }
}

fn replan(c: &mut Criterion) {
    let mut group = c.benchmark_group("replan");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(3));
    let mut walking = Walking::start();
    group.bench_function("walk24", |b| {
        b.iter_custom(|repeats| (0..repeats).map(|_| walking.replan()).sum())
    });
    group.finish();
}

criterion_group!(benches, cold, replan);
criterion_main!(benches);
