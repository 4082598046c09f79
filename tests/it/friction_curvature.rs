//! Guards: the friction cone's curvature that the problem adds to the
//! Gauss-Newton Hessian is the exact `μ ∇²g` of the friction row along the
//! coordinates the force is linear in (CoM, end position, CMP offset), with
//! `μ` the barrier multiplier, and it is positive semidefinite.

use nalgebra::{DMatrix, DVector};
use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::{input, tangent};
use sbcd_ocp::SbcdProblem;
use sbcd_ocp::constraint::{FRICTION, end_row};
use sbcd_solver::{KnotDerivatives, Problem};

#[test]
fn friction_curvature_matches_the_rows_hessian() {
    let problem = SbcdProblem::new(
        Task::seed_walk(2)
            .instantiate(&RobotFile::seed_biped())
            .unwrap(),
    )
    .unwrap();
    let layout = problem.layout();
    let (ndx, nu) = (layout.ndx(), layout.nu());
    let nc = problem.num_constraints(0);
    let (states, inputs) = problem.reference_guess();
    let mut data = problem.create_knot_data(0);
    let mut g = DVector::zeros(nc);
    // (knot, sideways lean, step): at knot 1 the single stance force is vertical,
    // i.e. exactly at the cone's apex, where ρ = ς and the step must be tiny.
    for (knot, tangential_force, h) in [
        (0, 0.0, 1e-4),
        (0, 3.0, 1e-4),
        (1, 0.0, 1e-8),
        (1, -0.2, 1e-6),
        (2, 25.0, 1e-4),
    ] {
        let x = states[knot].clone();
        let mut u = inputs[knot].clone();
        // Lean the force lines sideways by a chosen amount via the CMP offsets.
        for l in 0..2 {
            u[layout.input_end(l) + input::CMP_OFFSET + 1] += tangential_force / 400.0;
        }
        let multipliers: Vec<f64> = (0..nc).map(|r| -1.0 - r as f64 / nc as f64).collect();
        let mut out = KnotDerivatives::zeros(ndx, nu, nc);
        problem.add_constraint_curvature(knot, &x, &u, &mut data, &multipliers, &mut out);
        // Coordinates (is_input, index): the CoM, then per end its position
        // and CMP offset (the CoM is shared by both ends' rows).
        let mut coords: Vec<(bool, usize)> = (0..3).map(|j| (false, tangent::COM + j)).collect();
        for l in 0..2 {
            coords
                .extend((0..3).map(|j| (false, layout.tangent_end(l) + tangent::END_POSITION + j)));
            coords.extend((0..3).map(|j| (true, layout.input_end(l) + input::CMP_OFFSET + j)));
        }
        let n = coords.len();
        // Σ_l μ_l g_l over the friction rows of the ends in contact.
        let mut weighted_rows = |dz: &[(usize, f64)]| {
            let mut dx = DVector::zeros(ndx);
            let mut up = u.clone();
            for &(c, v) in dz {
                let (is_input, i) = coords[c];
                if is_input { up[i] += v } else { dx[i] += v }
            }
            let mut xp = x.clone();
            problem.integrate(&x, &dx, &mut xp);
            problem.constraints(knot, &xp, &up, &mut data, &mut g);
            (0..2)
                .filter(|&l| problem.definition().contacts.in_contact(knot, l))
                .map(|l| multipliers[end_row(l) + FRICTION] * g[end_row(l) + FRICTION])
                .sum::<f64>()
        };
        let mut expected = DMatrix::zeros(n, n);
        for a in 0..n {
            for b in 0..n {
                expected[(a, b)] = (weighted_rows(&[(a, h), (b, h)])
                    - weighted_rows(&[(a, h), (b, -h)])
                    - weighted_rows(&[(a, -h), (b, h)])
                    + weighted_rows(&[(a, -h), (b, -h)]))
                    / (4.0 * h * h);
            }
        }
        let block = |(ia, a): (bool, usize), (ib, b): (bool, usize)| match (ia, ib) {
            (false, false) => out.cost_xx[(a, b)],
            (true, true) => out.cost_uu[(a, b)],
            (true, false) => out.cost_ux[(a, b)],
            (false, true) => out.cost_ux[(b, a)],
        };
        let scale = expected.amax().max(1.0);
        let mut added = DMatrix::zeros(n, n);
        for a in 0..n {
            for b in 0..n {
                added[(a, b)] = block(coords[a], coords[b]);
                assert!(
                    (added[(a, b)] - expected[(a, b)]).abs() <= 1e-4 * scale,
                    "knot {knot}, f_t shift {tangential_force}: entry ({a}, {b}) = {:e}, Σ μ ∇²g = {:e}",
                    added[(a, b)],
                    expected[(a, b)]
                );
            }
        }
        let eigen = added.symmetric_eigenvalues();
        assert!(
            eigen.min() >= -1e-9 * eigen.amax().max(1.0),
            "not PSD: {eigen}"
        );
    }
}
