//! Per-knot cost of the SBCD transition: `f` alone, and `f` with `F_x`,
//! `F_u` (two ends, the default 16 midpoint sub-steps, a double-support knot of the seed's walk).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, UnitQuaternion, Vector3};
use sbcd::model::{Input, ModelParams, Robot, Sbcd, State};

fn knot() -> (Vec<f64>, Vec<f64>) {
    let mut state = State::zeros(2);
    state.com = Vector3::new(0.05, 0.02, 0.72);
    state.base = UnitQuaternion::from_euler_angles(0.05, -0.03, 0.2);
    state.com_velocity = Vector3::new(0.3, -0.05, 0.01);
    state.angular_momentum = Vector3::new(0.02, -0.01, 0.03);
    state.ends[0].position = Vector3::new(0.0, -0.14, 0.0);
    state.ends[1].position = Vector3::new(0.2, 0.14, 0.0);
    let mut input = Input::zeros(2);
    input.duration = 1.0;
    for (l, end) in input.ends.iter_mut().enumerate() {
        end.stiffness = 2.6 + 0.1 * l as f64;
        end.cmp_offset = Vector3::new(0.01, -0.005, 0.0);
        end.moment = Vector3::new(0.001, 0.002, -0.001);
        end.velocity = Vector3::new(0.0, 0.0, 0.0);
    }
    (state.to_flat(), input.to_flat())
}

fn transition(c: &mut Criterion) {
    let model =
        Sbcd::new(Robot::default(), ModelParams::default(), 2).expect("seed robot is valid");
    let layout = model.layout();
    let (x, u) = knot();
    let mut data = model.create_data();
    let mut x_next = vec![0.0; layout.nx()];
    let mut fx = DMatrix::zeros(layout.ndx(), layout.ndx());
    let mut fu = DMatrix::zeros(layout.ndx(), layout.nu());

    c.bench_function("transition/f (2 ends, default model)", |b| {
        b.iter(|| model.step(black_box(&x), black_box(&u), &mut data, &mut x_next))
    });
    c.bench_function("transition/f+F_x+F_u (2 ends, default model)", |b| {
        b.iter(|| {
            model.step_with_jacobians(
                black_box(&x),
                black_box(&u),
                &mut data,
                &mut x_next,
                &mut fx,
                &mut fu,
            )
        })
    });
    c.bench_function(
        "transition/step then jacobians (2 ends, default model)",
        |b| {
            b.iter(|| {
                model.step(black_box(&x), black_box(&u), &mut data, &mut x_next);
                model.jacobians(black_box(&x), black_box(&u), &mut data, &mut fx, &mut fu)
            })
        },
    );
}

criterion_group!(benches, transition);
criterion_main!(benches);
