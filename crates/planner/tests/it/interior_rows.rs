//! Guards `PlannerSettings::interior_rows`: a loop at 50 Hz with the rows
//! inside the intervals on executes plans that hold every row along the
//! interval it runs (by the RK4 check at 20 samples, against the task's
//! own limits), across a phase's end, with every replan converged; the
//! same window's plan without them leaves the friction cone or the box
//! inside its intervals, so the check can tell them apart.

use sbcd_io::task::{RobotFile, Task};
use sbcd_planner::closed_loop::{ClosedLoop, LoopSettings, Schedule};
use sbcd_planner::interval_check::{IntervalViolations, check_inside_intervals};
use sbcd_planner::plant::Plant;
use sbcd_planner::{Planner, PlannerSettings};

/// Samples per interval of the check.
const SAMPLES: usize = 20;

/// The figures that break the targets (docs/problem.md, section 5,
/// "The choice today"): the cone by 1e-3 N, the CoP, the torsion, the box
/// and the extents by 1 mm.
fn outside(v: &IntervalViolations) -> Vec<String> {
    [
        ("friction [N]", v.friction.value, 1e-3),
        ("CoP [m]", v.cop.value, 1e-3),
        ("torsion [m]", v.torsion.value, 1e-3),
        ("box [m]", v.kinematic_box.value, 1e-3),
        ("extent [m]", v.extent.value, 1e-3),
    ]
    .into_iter()
    .filter(|&(_, value, limit)| value > limit)
    .map(|(what, value, limit)| format!("{what} {value:.3e} > {limit:e}"))
    .collect()
}

fn cold_walk(interior_rows: bool) -> Planner {
    let (task, robot) = (Task::seed_walk(8), RobotFile::seed_biped());
    let settings = PlannerSettings {
        interior_rows,
        ..PlannerSettings::default()
    };
    let mut planner = crate::common::planner(&task, &robot, settings).unwrap();
    let cold = planner.solve_cold().unwrap();
    assert!(cold.status.is_converged(), "{cold:?}");
    planner
}

#[test]
fn a_loop_with_the_rows_inside_the_intervals_runs_plans_that_hold_them() {
    let without = cold_walk(false);
    let v = check_inside_intervals(
        without.problem(),
        without.states(),
        without.inputs(),
        SAMPLES,
    )
    .unwrap();
    assert!(
        !outside(&v).is_empty(),
        "the plan without the rows inside the intervals holds them: {v:?}"
    );

    let planner = cold_walk(true);
    assert!(planner.problem().interior_rows());
    let v = check_inside_intervals(
        planner.problem(),
        planner.states(),
        planner.inputs(),
        SAMPLES,
    )
    .unwrap();
    assert_eq!(outside(&v), Vec::<String>::new(), "the cold plan");
    let plant = Plant::of_problem(planner.problem().definition()).unwrap();
    let settings = LoopSettings {
        schedule: Schedule::Rate(50.0),
        ..LoopSettings::default()
    };
    let mut closed_loop = ClosedLoop::new(planner, plant, settings).unwrap();
    let mut shifts = 0;
    while closed_loop.time_s() < 1.6 {
        let tick = closed_loop.tick().unwrap().unwrap();
        let report = tick.replan;
        assert!(report.status.is_converged(), "{report:?}");
        shifts += report.dropped_intervals;
        // The interval the plant runs next: the running phase's remainder.
        let p = closed_loop.planner();
        let v = check_inside_intervals(p.problem(), &p.states()[..2], &p.inputs()[..1], SAMPLES)
            .unwrap();
        let t = closed_loop.time_s();
        assert_eq!(outside(&v), Vec::<String>::new(), "the plan at {t} s");
    }
    assert!(shifts >= 1, "the loop crossed no phase's end");
}

/// Guards the committed phases' remainders: a replan inside a running
/// phase keeps the input the phase started with (the running input
/// anchor), and its rows inside interval 0 are the remainder's, whose hull
/// pieces are the phase's, clipped (`sbcd_model::hull`), so that input
/// still holds them: the seed walk at 50 Hz converges on every replan over
/// its first five phases. With the pieces cut afresh over each remainder,
/// the ticks in the first 0.2 s of the fifth phase (from 4.04 s) ended
/// `constraints_violated`, a CoP row at the first tangent point outside by
/// up to 2.3e-6.
#[test]
fn every_replan_inside_a_committed_phase_converges_with_the_rows_on() {
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/tasks/walk.json");
    let loaded = sbcd_io::load::load_problem(&file).unwrap();
    let (task, robot) = loaded.task.unwrap();
    let settings = PlannerSettings {
        interior_rows: true,
        ..PlannerSettings::default()
    };
    let mut planner = crate::common::planner(&task, &robot, settings).unwrap();
    assert!(planner.solve_cold().unwrap().status.is_converged());
    let plant = Plant::of_problem(planner.problem().definition()).unwrap();
    let settings = LoopSettings {
        schedule: Schedule::Rate(50.0),
        ..LoopSettings::default()
    };
    let mut closed_loop = ClosedLoop::new(planner, plant, settings).unwrap();
    while closed_loop.time_s() < 4.3 {
        let tick = closed_loop.tick().unwrap().unwrap();
        let report = tick.replan;
        let t = tick.time_s;
        assert!(report.status.is_converged(), "at {t:.2} s: {report:?}");
    }
}

#[test]
fn the_rows_inside_the_intervals_cannot_be_turned_on_once_the_planner_is_sized() {
    let mut planner = crate::common::cold_walk_planner(PlannerSettings::default());
    let on = PlannerSettings {
        interior_rows: true,
        ..PlannerSettings::default()
    };
    let error = planner.set_settings(on).unwrap_err().to_string();
    assert!(error.contains("interior_rows"), "{error}");
    assert!(!planner.settings().interior_rows);
}
