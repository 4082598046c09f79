use sbcd::solver::benchmarks::{LqrProblem, Unicycle};
use sbcd::solver::{NoObserver, Settings, Solver};
fn main() {
    for n in [24usize, 100, 384] {
        let p = LqrProblem::benchmark(25, 27, n);
        let (xs, us) = p.initial_guess();
        let mut s = Solver::new(&p, Settings::default()).unwrap();
        let mut best = f64::MAX;
        let mut rep = None;
        for _ in 0..30 {
            let r = s.solve(&p, &xs, &us, &mut NoObserver).unwrap();
            if r.solve_time_s < best {
                best = r.solve_time_s;
                rep = Some(r);
            }
        }
        let r = rep.unwrap();
        println!(
            "lqr N={n}: {:.4} ms/iter (it {}), lin {:.4} bw {:.4} fw {:.4} ms",
            best * 1e3 / r.iterations as f64,
            r.iterations,
            r.times.linearize_s * 1e3,
            r.times.backward_s * 1e3,
            r.times.forward_s * 1e3
        );
    }
    let p = Unicycle::benchmark(200);
    let (xs, us) = p.initial_guess();
    let mut s = Solver::new(&p, Settings::default()).unwrap();
    let mut best = f64::MAX;
    let mut rep = None;
    for _ in 0..100 {
        let r = s.solve(&p, &xs, &us, &mut NoObserver).unwrap();
        if r.solve_time_s < best {
            best = r.solve_time_s;
            rep = Some(r);
        }
    }
    let r = rep.unwrap();
    println!(
        "unicycle: {:.4} ms/iter (it {}), lin {:.4} bw {:.4} fw {:.4} ms",
        best * 1e3 / r.iterations as f64,
        r.iterations,
        r.times.linearize_s * 1e3,
        r.times.backward_s * 1e3,
        r.times.forward_s * 1e3
    );
}
