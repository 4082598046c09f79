//! A random LQR with a gapped initial guess is solved in one Newton step,
//! and the solution equals a dense KKT solve of the same QP to 1e-9.

use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sbcd_solver::benchmarks::{LqrModel, LqrProblem};
use sbcd_solver::{IterationInfo, ObserverAction, Rollout, Settings, Solver, Status};

fn random_matrix(rng: &mut StdRng, r: usize, c: usize, scale: f64) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| scale * rng.random_range(-1.0..1.0))
}

/// Solves min Σ ½xᵀQx + ½uᵀRu + xᵀNu + qᵀx + rᵀu + terminal s.t. dynamics,
/// with variables z = [x_1 … x_N, u_0 … u_{N−1}], by one dense KKT system.
fn dense_kkt(m: &LqrModel, n: usize, x0: &DVector<f64>) -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
    let nx = m.a.nrows();
    let nu = m.b.ncols();
    let xi = |k: usize| (k - 1) * nx; // k = 1 ..= N
    let ui = |k: usize| n * nx + k * nu; // k = 0 .. N
    let nz = n * (nx + nu);
    let nc = n * nx;
    let mut kkt = DMatrix::zeros(nz + nc, nz + nc);
    let mut rhs = DVector::zeros(nz + nc);
    for k in 0..n {
        // Input terms (and the x_0-dependent cross term at k = 0).
        kkt.view_mut((ui(k), ui(k)), (nu, nu)).copy_from(&m.r);
        let mut h_u = m.r_lin.clone();
        if k == 0 {
            h_u += m.n.transpose() * x0;
        } else {
            kkt.view_mut((xi(k), xi(k)), (nx, nx)).copy_from(&m.q);
            kkt.view_mut((xi(k), ui(k)), (nx, nu)).copy_from(&m.n);
            kkt.view_mut((ui(k), xi(k)), (nu, nx))
                .copy_from(&m.n.transpose());
            rhs.rows_mut(xi(k), nx).copy_from(&(-&m.q_lin));
        }
        rhs.rows_mut(ui(k), nu).copy_from(&(-h_u));
        // Constraint x_{k+1} − A x_k − B u_k = f (+ A x_0 at k = 0).
        let row = nz + k * nx;
        kkt.view_mut((row, xi(k + 1)), (nx, nx))
            .copy_from(&DMatrix::identity(nx, nx));
        kkt.view_mut((row, ui(k)), (nx, nu)).copy_from(&(-&m.b));
        let mut c = m.f.clone();
        if k == 0 {
            c += &m.a * x0;
        } else {
            kkt.view_mut((row, xi(k)), (nx, nx)).copy_from(&(-&m.a));
        }
        rhs.rows_mut(row, nx).copy_from(&c);
    }
    kkt.view_mut((xi(n), xi(n)), (nx, nx)).copy_from(&m.q);
    rhs.rows_mut(xi(n), nx).copy_from(&(-&m.q_lin));
    // Mirror the constraint block into the upper right.
    let c_block = kkt.view((nz, 0), (nc, nz)).into_owned();
    kkt.view_mut((0, nz), (nz, nc))
        .copy_from(&c_block.transpose());
    let sol = kkt.lu().solve(&rhs).expect("regular KKT matrix");
    let mut xs = vec![x0.clone()];
    xs.extend((1..=n).map(|k| sol.rows(xi(k), nx).into_owned()));
    let us = (0..n).map(|k| sol.rows(ui(k), nu).into_owned()).collect();
    (xs, us)
}

#[test]
fn random_lqr_takes_one_full_step_and_matches_the_kkt_solution() {
    let mut rng = StdRng::seed_from_u64(7);
    let (nx, nu, n) = (4, 3, 6);
    let mq = random_matrix(&mut rng, nx, nx, 1.0);
    let mr = random_matrix(&mut rng, nu, nu, 1.0);
    let model = LqrModel {
        a: DMatrix::identity(nx, nx) + random_matrix(&mut rng, nx, nx, 0.3),
        b: random_matrix(&mut rng, nx, nu, 1.0),
        f: DVector::from_fn(nx, |_, _| rng.random_range(-1.0..1.0)),
        q: &mq * mq.transpose() + DMatrix::identity(nx, nx),
        r: &mr * mr.transpose() + DMatrix::identity(nu, nu),
        n: random_matrix(&mut rng, nx, nu, 0.1),
        q_lin: DVector::from_fn(nx, |_, _| rng.random_range(-1.0..1.0)),
        r_lin: DVector::from_fn(nu, |_, _| rng.random_range(-1.0..1.0)),
    };
    let problem = LqrProblem::new(n, model.clone()).unwrap();
    let x0 = DVector::from_fn(nx, |_, _| rng.random_range(-1.0..1.0));
    // A gapped, arbitrary guess: the Newton step must close every gap.
    let mut xs: Vec<DVector<f64>> = (0..=n)
        .map(|_| DVector::from_fn(nx, |_, _| rng.random_range(-2.0..2.0)))
        .collect();
    xs[0] = x0.clone();
    let us: Vec<DVector<f64>> = (0..n)
        .map(|_| DVector::from_fn(nu, |_, _| rng.random_range(-2.0..2.0)))
        .collect();

    let mut solver = Solver::new(&problem, Settings::default()).unwrap();
    let mut steps = Vec::new();
    let mut observer = |info: &IterationInfo, _r: Rollout<'_>| {
        steps.push(info.step);
        ObserverAction::Continue
    };
    let report = solver.solve(&problem, &xs, &us, &mut observer).unwrap();
    assert_eq!(report.status, Status::Converged);
    // One full step, then one iteration that confirms convergence.
    assert_eq!(report.iterations, 2);
    assert!((steps[1] - 1.0).abs() < 1e-15, "steps {steps:?}");
    assert!(report.max_gap < 1e-12);

    let (kkt_x, kkt_u) = dense_kkt(&model, n, &x0);
    for k in 0..=n {
        let err = (&solver.states()[k] - &kkt_x[k]).amax();
        assert!(err < 1e-9, "state {k}: {err}");
    }
    for k in 0..n {
        let err = (&solver.inputs()[k] - &kkt_u[k]).amax();
        assert!(err < 1e-9, "input {k}: {err}");
    }
}
