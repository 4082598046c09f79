"""Times Crocoddyl's FDDP on the two benchmark problems, side by side with
`sbcd bench` on the same machine (one thread), in alternating rounds.

    pip install crocoddyl==3.2.1
    cargo build --release -p sbcd-cli
    python3 benches/crocoddyl_side_by_side.py [--rounds R] [--sbcd PATH ...]

Each round times, per problem, 30 Crocoddyl solves (10 at N = 384) and then
the same number of solves of each given `sbcd` binary (default
target/release/sbcd; give a second one, e.g. a build made with
`RUSTFLAGS="-C target-cpu=native" cargo build --release`, to compare builds). A round's
figure is the median solve; the ratio is ours over Crocoddyl's in the same
round, and the summary gives the median and range of the rounds' ratios,
which a busy machine shifts much less than the absolute times.

Crocoddyl reports 1 iteration for the LQR but runs two backward passes (the
second one confirms convergence), which `sbcd` counts as 2 iterations: the
LQR figures are per backward pass (a solve over two); the unicycle's are per
solve.
"""

import argparse
import os
import statistics
import subprocess
import time

import numpy as np
import crocoddyl

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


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


def crocoddyl_ms(make, repeats):
    """Median solve time in ms, iterations, cost."""
    problem, xs, us = make()
    times = []
    for _ in range(repeats):
        solver = crocoddyl.SolverFDDP(problem)
        start = time.perf_counter()
        solver.solve(xs, us, 100, False)
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e3, solver.iter, solver.cost


def sbcd_ms(binary, problem, horizon, repeats):
    """Median time per iteration in ms and iterations, from `sbcd bench`."""
    out = subprocess.run(
        [binary, "bench", "--problem", problem, "--horizon", str(horizon),
         "--repeats", str(repeats)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, check=True)
    row = out.stdout.strip().splitlines()[-1].split()
    return float(row[5]), int(row[3])


CASES = [
    ("lqr(25, 27) N = 24", "lqr", 24, lambda: lqr(25, 27, 24), 30),
    ("lqr(25, 27) N = 100", "lqr", 100, lambda: lqr(25, 27, 100), 30),
    ("lqr(25, 27) N = 384", "lqr", 384, lambda: lqr(25, 27, 384), 10),
    ("unicycle N = 200", "unicycle", 200, lambda: unicycle(200), 30),
]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--sbcd", nargs="*",
                        default=[os.path.join(ROOT, "target", "release", "sbcd")])
    args = parser.parse_args()
    figures = {}
    for _ in range(args.rounds):
        for name, problem, horizon, make, repeats in CASES:
            croc, iterations, cost = crocoddyl_ms(make, repeats)
            # Per backward pass for the LQR, per solve for the unicycle.
            croc = croc / 2 if problem == "lqr" else croc
            row = figures.setdefault(name, {"crocoddyl": [], "cost": cost,
                                            "iterations": iterations})
            row["crocoddyl"].append(croc)
            for binary in args.sbcd:
                per_iteration, ours_iterations = sbcd_ms(binary, problem, horizon, repeats)
                ours = per_iteration if problem == "lqr" else per_iteration * ours_iterations
                row.setdefault(binary, []).append(ours)
    for name, row in figures.items():
        croc = row["crocoddyl"]
        print(f"{name}: Crocoddyl {statistics.median(croc):.3f} ms "
              f"({row['iterations']} iterations, J = {row['cost']:.7f})")
        for binary in args.sbcd:
            ours = row[binary]
            ratios = [o / c for o, c in zip(ours, croc)]
            shown = os.path.relpath(binary, ROOT) if os.path.isabs(binary) else binary
            print(f"  {shown}: {statistics.median(ours):.3f} ms, ratio "
                  f"{statistics.median(ratios):.2f} ({min(ratios):.2f}-{max(ratios):.2f})")


if __name__ == "__main__":
    main()
