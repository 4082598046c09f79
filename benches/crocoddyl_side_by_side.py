"""Times Crocoddyl's FDDP on the two benchmark problems, for a side-by-side
comparison with `sbcd bench` on the same machine (one thread).

    pip install crocoddyl==3.2.1
    python3 benches/crocoddyl_side_by_side.py

Prints the median solve time of 30 solves and Crocoddyl's iteration count.
Crocoddyl reports 1 iteration for the LQR but runs two backward passes (the
second one confirms convergence), which `sbcd` counts as 2 iterations: the
per-iteration figure to compare with `sbcd bench` is the solve time / 2.
"""

import time

import numpy as np
import crocoddyl


def lqr(nx, nu, horizon):
    # Crocoddyl's default LQR action: A = I, B = I (first nu columns), Q = R = I,
    # linear terms 1, no cross term: J* = -349 for (25, 27) at N = 24.
    model = crocoddyl.ActionModelLQR(nx, nu)
    problem = crocoddyl.ShootingProblem(np.zeros(nx), [model] * horizon, model)
    return problem, [np.zeros(nx)] * (horizon + 1), [np.zeros(nu)] * horizon


def unicycle(horizon):
    model = crocoddyl.ActionModelUnicycle()
    terminal = crocoddyl.ActionModelUnicycle()
    terminal.costWeights = np.array([100.0, 100.0])
    x0 = np.array([-1.0, -1.0, 1.0])
    problem = crocoddyl.ShootingProblem(x0, [model] * horizon, terminal)
    return problem, [x0] * (horizon + 1), [np.zeros(2)] * horizon


def bench(name, make, repeats=30):
    problem, xs, us = make()
    times = []
    for _ in range(repeats):
        solver = crocoddyl.SolverFDDP(problem)
        start = time.perf_counter()
        solver.solve(xs, us, 100, False)
        times.append(time.perf_counter() - start)
    times.sort()
    median = times[len(times) // 2]
    print(f"{name}: {solver.iter} iterations, J = {solver.cost:.7f}, "
          f"median solve {median * 1e3:.4f} ms")


if __name__ == "__main__":
    bench("lqr(25, 27) N = 24", lambda: lqr(25, 27, 24))
    bench("lqr(25, 27) N = 100", lambda: lqr(25, 27, 100))
    bench("lqr(25, 27) N = 384", lambda: lqr(25, 27, 384))
    bench("unicycle N = 200", lambda: unicycle(200))
