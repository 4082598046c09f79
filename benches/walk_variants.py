"""Solves 45 variants of the seed's walk and prints the iteration counts:
a robustness check of the solver over small changes of the task.

    cargo build --release -p sbcd-cli
    python3 benches/walk_variants.py [path/to/sbcd]

The variants cross rotation_substeps (10, 11, 13, 16, 20), the number of
steps (8, 12, 16) and the step length (0.15, 0.2, 0.25 m) of
data/tasks/walk.json; each is solved from its default initial guess with an
iteration cap of 1500. Which local optimum a walk reaches, and in how many
iterations, changes chaotically with such details (and with the last bits
of rounding), so the distribution is the figure to compare, not one count.
"""

import json
import os
import re
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    sbcd = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "target", "release", "sbcd")
    with open(os.path.join(ROOT, "data", "tasks", "walk.json")) as f:
        base = json.load(f)
    base["robot"] = os.path.join(ROOT, "data", "robots", "seed-biped.json")
    counts, failures = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for substeps in (10, 11, 13, 16, 20):
            for steps in (8, 12, 16):
                for length in (0.15, 0.2, 0.25):
                    task = json.loads(json.dumps(base))
                    name = f"walk_{substeps}_{steps}_{length}"
                    task["name"] = name
                    task["model"]["rotation_substeps"] = substeps
                    task["reference"]["steps"] = steps
                    task["reference"]["step_length"] = length
                    path = os.path.join(tmp, name + ".json")
                    with open(path, "w") as f:
                        json.dump(task, f)
                    run = subprocess.run(
                        [sbcd, "solve", path, "--max-iter", "1500",
                         "--out", os.path.join(tmp, "solution.json"), "--force"],
                        capture_output=True, text=True)
                    lines = run.stderr.strip().splitlines()
                    match = re.search(r": (\w+) after (\d+) iterations", lines[-1] if lines else "")
                    if match is None:
                        sys.exit(f"{name}: sbcd exited with {run.returncode}: {run.stderr.strip()}")
                    status, iterations = match.group(1), int(match.group(2))
                    print(f"{name}: {status}, {iterations} iterations", flush=True)
                    counts.append(iterations)
                    if status != "converged":
                        failures.append(name)
    print(f"{len(counts)} variants, {len(counts) - len(failures)} converged; iterations "
          f"median {statistics.median(counts):.0f}, min {min(counts)}, max {max(counts)}")
    if failures:
        print("not converged: " + ", ".join(failures))


if __name__ == "__main__":
    main()
