"""Solves variants of the seed's walk and prints the iteration counts and
the total solve time: a robustness check of the solver over small changes
of the task.

    cargo build --release -p sbcd-cli
    python3 benches/walk_variants.py [--long] [--json] [--task TASK] [path/to/sbcd]

The variants cross rotation_substeps (10, 11, 13, 16, 20), the number of
steps (8, 12, 16: twice as many phases) and the step length (0.15, 0.2,
0.25 m: the landing spots and the cycle's stride scaled from the shipped
0.2 m) of TASK (default data/tasks/walk.json; 45 walks); `--long` adds 8 walks of 50 and 100 steps
(rotation_substeps 10 and 13, step length 0.15 and 0.2 m). Each is solved
from its default initial guess with an iteration cap of 1500. Which local
optimum a walk reaches, and in how many iterations, changes chaotically
with such details (and with the last bits of rounding), so the
distribution and the total time are the figures to compare, not one count.
"""

import json
import os
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "examples", "python"))
from sweep_ray import walk_variant  # noqa: E402  (the task dict's step count and length)


def variants(long):
    grid = [(substeps, steps, length)
            for substeps in (10, 11, 13, 16, 20)
            for steps in (8, 12, 16)
            for length in (0.15, 0.2, 0.25)]
    if long:
        grid += [(substeps, steps, length)
                 for substeps in (10, 13)
                 for steps in (50, 100)
                 for length in (0.15, 0.2)]
    return grid


def main():
    args = sys.argv[1:]
    long = "--long" in args
    as_json = "--json" in args
    args = [a for a in args if a not in ("--long", "--json")]
    task_file = os.path.join(ROOT, "data", "tasks", "walk.json")
    if "--task" in args:
        i = args.index("--task")
        task_file = os.path.abspath(args[i + 1])
        del args[i:i + 2]
    sbcd = args[0] if args else os.path.join(ROOT, "target", "release", "sbcd")
    with open(task_file) as f:
        base = json.load(f)
    base["robot"] = os.path.join(ROOT, "data", "robots", "seed-biped.json")
    counts, failures, seconds, trials = [], [], 0.0, 0
    with tempfile.TemporaryDirectory() as tmp:
        for substeps, steps, length in variants(long):
            task = walk_variant(base, steps, length, substeps)
            name = task["name"]
            path = os.path.join(tmp, name + ".json")
            with open(path, "w") as f:
                json.dump(task, f)
            run = subprocess.run(
                [sbcd, "solve", path, "--max-iter", "1500", "--json",
                 "--out", os.path.join(tmp, "solution.json"), "--force"],
                capture_output=True, text=True)
            try:
                result = json.loads(run.stdout)
            except json.JSONDecodeError:
                sys.exit(f"{name}: sbcd exited with {run.returncode}: {run.stderr.strip()}")
            status, iterations = result["status"], result["iterations"]
            seconds += result["solve_time_s"]
            trials += result["trials"]
            print(f"{name}: {status}, {iterations} iterations", flush=True,
                  file=sys.stderr if as_json else sys.stdout)
            counts.append(iterations)
            if status != "converged":
                failures.append(name)
    if as_json:
        print(json.dumps({
            "variants": len(counts), "converged": len(counts) - len(failures),
            "median_iterations": statistics.median(counts), "min_iterations": min(counts),
            "max_iterations": max(counts), "trials_per_iteration": trials / sum(counts),
            "solve_time_s": seconds, "not_converged": failures}))
        return
    print(f"{len(counts)} variants, {len(counts) - len(failures)} converged; iterations "
          f"median {statistics.median(counts):.0f}, min {min(counts)}, max {max(counts)}; "
          f"trial points per iteration {trials / sum(counts):.2f}; "
          f"solve time {seconds:.1f} s in all")
    if failures:
        print("not converged: " + ", ".join(failures))


if __name__ == "__main__":
    main()
