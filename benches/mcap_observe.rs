//! Cost of logging solver iterations to MCAP, for a 25-knot (24-interval),
//! two-end walking rollout; the file goes to the temp folder:
//! - `mcap_observe_25_knots_2_ends/inline_*`: one `observe` call writing
//!   inline, per chunk compression: the CPU an iteration's log takes;
//! - printed after them: `observe` with the default options (writer
//!   thread, no compression), calls `SOLVER_ITERATION` apart (about a walk iteration,
//!   spent spinning), median and 99th percentile over 400 calls: what a
//!   solver iteration waits for (criterion cannot pace calls);
//! - `walk_solve/*`: the seed's walk solved (with the settings `sbcd solve`
//!   uses) with no observer and with an [`McapObserver`] (default options)
//!   logging every iteration; printed after them, for each kind of log
//!   (writer thread or inline; lz4, zstd or none), over 101 paired rounds:
//!   the median of its solve time over the same round's unlogged solve, its
//!   fastest solve over the fastest unlogged one (what it costs when nothing
//!   else runs: interference only adds time), the median time inside one
//!   `observe` call, and the solver's own work time over the unlogged
//!   solve's.

use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{DVector, UnitQuaternion, Vector3};
use sbcd::io::task::{RobotFile, Task};
use sbcd::mcap::{LogCompression, LogInfo, LogOptions, McapObserver, SceneConfig};
use sbcd::model::layout::{Layout, input, point, write_quat, write_vec3};
use sbcd::model::{ModelParams, Robot, Sbcd};
use sbcd::ocp::SbcdProblem;
use sbcd::ocp::{ContactSequence, Surface};
use sbcd::solver::{
    IterationInfo, NoObserver, Observer, ObserverAction, Rollout, SolveReport, Solver,
};

const N: usize = 24;
/// Rounds of the paired walk solves.
const PAIRED_ROUNDS: usize = 101;
/// Time between two `observe` calls in the writer-thread case.
const SOLVER_ITERATION: Duration = Duration::from_micros(1500);

fn contacts() -> Vec<Vec<Option<usize>>> {
    (0..N)
        .map(|k| match k % 4 {
            1 => vec![Some(0), None],
            3 => vec![None, Some(0)],
            _ => vec![Some(0), Some(0)],
        })
        .collect()
}

fn rollout() -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
    let layout = Layout::new(2);
    let schedule = contacts();
    let mut feet = [Vector3::new(0.0, -0.14, 0.0), Vector3::new(0.0, 0.14, 0.0)];
    let (mut states, mut inputs) = (Vec::new(), Vec::new());
    for k in 0..=N {
        let mut x = DVector::zeros(layout.nx());
        write_vec3(
            x.as_mut_slice(),
            point::COM,
            &Vector3::new(0.1 * k as f64, 0.03 * (k as f64).sin(), 0.72),
        );
        write_quat(x.as_mut_slice(), point::BASE, &UnitQuaternion::identity());
        write_vec3(
            x.as_mut_slice(),
            point::COM_VELOCITY,
            &Vector3::new(0.1, 0.0, 0.0),
        );
        x[point::TIME] = k as f64;
        for (l, foot) in feet.iter().enumerate() {
            let o = layout.point_end(l);
            write_vec3(x.as_mut_slice(), o + point::END_POSITION, foot);
            write_quat(
                x.as_mut_slice(),
                o + point::END_ORIENTATION,
                &UnitQuaternion::identity(),
            );
        }
        states.push(x);
        if k == N {
            break;
        }
        let mut u = DVector::zeros(layout.nu());
        u[input::DURATION] = 1.0;
        for (l, foot) in feet.iter_mut().enumerate() {
            let o = layout.input_end(l);
            if schedule[k][l].is_some() {
                u[o + input::STIFFNESS] = 2.6;
            } else {
                write_vec3(
                    u.as_mut_slice(),
                    o + input::VELOCITY,
                    &Vector3::new(0.4, 0.0, 0.0),
                );
                *foot += Vector3::new(0.4, 0.0, 0.0);
            }
        }
        inputs.push(u);
    }
    (states, inputs)
}

/// A fresh log at `path` with the given chunk compression, written inline or
/// by the writer thread.
fn create_log(
    path: &Path,
    scene: &SceneConfig,
    compression: LogCompression,
    writer_thread: bool,
) -> McapObserver {
    let options = LogOptions {
        compression,
        writer_thread,
        layout_file: false,
    };
    McapObserver::create_with_options(path, true, scene.clone(), &LogInfo::default(), options)
        .unwrap()
}

fn bench_observe(c: &mut Criterion) {
    let (states, inputs) = rollout();
    let scene = SceneConfig::new(
        Sbcd::new(Robot::default(), ModelParams::default(), 2).unwrap(),
        vec!["right_foot".into(), "left_foot".into()],
        ContactSequence { rows: contacts() },
        vec![Surface::ground()],
    );
    let path = std::env::temp_dir().join(format!("sbcd-bench-observe-{}.mcap", std::process::id()));
    let mut group = c.benchmark_group("mcap_observe_25_knots_2_ends");
    for (name, compression) in [
        ("inline_none", LogCompression::None),
        ("inline_lz4", LogCompression::Lz4),
        ("inline_zstd", LogCompression::Zstd),
    ] {
        group.bench_function(name, |b| {
            b.iter_custom(|iters| {
                let mut observer = create_log(&path, &scene, compression, false);
                let mut info = IterationInfo::default();
                let mut elapsed = Duration::ZERO;
                for i in 0..iters {
                    info.iteration = i as usize;
                    info.cost = 1.0 / (1.0 + i as f64);
                    let start = Instant::now();
                    black_box(observer.observe(
                        black_box(&info),
                        Rollout {
                            states: &states,
                            inputs: &inputs,
                        },
                    ));
                    elapsed += start.elapsed();
                }
                observer.finish().unwrap();
                elapsed
            });
        });
    }
    group.finish();

    let mut observer =
        McapObserver::create(&path, true, scene.clone(), &LogInfo::default()).unwrap();
    let mut waits = Vec::new();
    for i in 0..400 {
        let until = Instant::now() + SOLVER_ITERATION;
        while Instant::now() < until {
            std::hint::spin_loop();
        }
        let info = IterationInfo {
            iteration: i,
            ..IterationInfo::default()
        };
        let start = Instant::now();
        black_box(observer.observe(
            &info,
            Rollout {
                states: &states,
                inputs: &inputs,
            },
        ));
        waits.push(start.elapsed().as_secs_f64() * 1e6);
    }
    observer.finish().unwrap();
    waits.sort_by(f64::total_cmp);
    eprintln!(
        "observe with the default options (writer thread, no compression), calls {} ms apart: median {:.1} µs, 99th percentile {:.1} µs",
        SOLVER_ITERATION.as_secs_f64() * 1e3,
        waits[200],
        waits[396]
    );
    let _ = std::fs::remove_file(&path);
}

fn bench_walk_solve(c: &mut Criterion) {
    let definition = Task::seed_walk(12)
        .instantiate(&RobotFile::seed_biped())
        .unwrap();
    let problem = SbcdProblem::new(definition).unwrap();
    let scene = SceneConfig::from_problem(&problem);
    let (states, inputs) = problem.reference_guess();
    let mut solver = Solver::new(&problem, problem.solver_settings()).unwrap();
    let path = std::env::temp_dir().join(format!("sbcd-bench-walk-{}.mcap", std::process::id()));
    let mut group = c.benchmark_group("walk_solve");
    group.sample_size(10);
    group.bench_function("no_log", |b| {
        b.iter(|| {
            black_box(
                solver
                    .solve(&problem, &states, &inputs, &mut NoObserver)
                    .unwrap(),
            )
        });
    });
    group.bench_function("mcap_log", |b| {
        b.iter(|| {
            let mut observer =
                McapObserver::create(&path, true, scene.clone(), &LogInfo::default()).unwrap();
            let report = solver
                .solve(&problem, &states, &inputs, &mut observer)
                .unwrap();
            observer.finish().unwrap();
            black_box(report)
        });
    });
    group.finish();
    let report = solver
        .solve(&problem, &states, &inputs, &mut NoObserver)
        .unwrap();
    eprintln!(
        "walk solve: {} iterations, status {:?}",
        report.iterations, report.status
    );

    // Paired: each round solves without a log and with each kind of log, in
    // a rotating order; the overhead of a kind is the median over rounds of
    // its solve time over the round's solve without a log (solve_time_s,
    // which includes the observer; creating and finishing the file do not
    // count). Besides: the time spent inside `observe`, and the solver's
    // own work (linearize, backward, forward), which a writer competing for
    // the core or the cache slows down.
    let kinds = [
        ("thread, none: the default", LogCompression::None, true),
        ("thread, lz4", LogCompression::Lz4, true),
        ("thread, zstd", LogCompression::Zstd, true),
        ("inline, none", LogCompression::None, false),
        ("inline, lz4", LogCompression::Lz4, false),
    ];
    let work = |r: &SolveReport| r.times.linearize_s + r.times.backward_s + r.times.forward_s;
    let mut figures = vec![[Vec::new(), Vec::new(), Vec::new(), Vec::new()]; kinds.len()];
    let mut plain_times = Vec::new();
    for round in 0..PAIRED_ROUNDS {
        let mut plain = (0.0, 0.0);
        let mut logged = [(0.0, 0.0, 0.0); 5];
        for j in 0..=kinds.len() {
            let which = (round + j) % (kinds.len() + 1);
            if which == 0 {
                let r = solver
                    .solve(&problem, &states, &inputs, &mut NoObserver)
                    .unwrap();
                plain = (r.solve_time_s, work(&r));
                continue;
            }
            let (_, compression, writer_thread) = kinds[which - 1];
            let mut timed = Timed {
                observer: create_log(&path, &scene, compression, writer_thread),
                seconds: 0.0,
            };
            let r = solver
                .solve(&problem, &states, &inputs, &mut timed)
                .unwrap();
            timed.observer.finish().unwrap();
            let per_call = timed.seconds / (r.iterations + 1) as f64;
            logged[which - 1] = (r.solve_time_s, work(&r), per_call);
        }
        plain_times.push(plain.0);
        for (f, l) in figures.iter_mut().zip(logged) {
            f[0].push(l.0 / plain.0 - 1.0);
            f[1].push(l.1 / plain.1 - 1.0);
            f[2].push(l.2);
            f[3].push(l.0);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let fastest = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let plain_fastest = fastest(&plain_times);
    for ((name, _, _), [total, own, per_call, times]) in kinds.iter().zip(&mut figures) {
        eprintln!(
            "walk solve with an iteration log ({name}), {PAIRED_ROUNDS} paired rounds: median {:+.1} % solve time, fastest {:+.1} % ({:.2} against {:.2} ms), {:.1} us per observe call, {:+.1} % solver work",
            100.0 * median(total),
            100.0 * (fastest(times) / plain_fastest - 1.0),
            1e3 * fastest(times),
            1e3 * plain_fastest,
            1e6 * median(per_call),
            100.0 * median(own)
        );
    }
    let _ = std::fs::remove_file(&path);
}

/// Times the calls of the observer it wraps.
struct Timed<O> {
    observer: O,
    seconds: f64,
}

impl<O: Observer> Observer for Timed<O> {
    fn observe(&mut self, info: &IterationInfo, rollout: Rollout<'_>) -> ObserverAction {
        let start = Instant::now();
        let action = self.observer.observe(info, rollout);
        self.seconds += start.elapsed().as_secs_f64();
        action
    }
}

criterion_group!(benches, bench_observe, bench_walk_solve);
criterion_main!(benches);
