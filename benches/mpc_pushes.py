"""Runs the closed loop of the seed's walk under a set of pushes, once per
tail guess, and prints which runs keep walking: a robustness check of the
replanning over where, when and which way the robot is pushed.

    cargo build --release -p sbcd-cli
    python3 benches/mpc_pushes.py [path/to/sbcd]

Each run is `sbcd mpc data/tasks/walk.json --replans 24 --max-iter 3000
--push AT_S,VX,VY --tail TAIL --json`: 24 replans, each solved to
convergence (or to its failure status). A run keeps walking when the CoM
height stays within 10 cm of nominal over the whole run. Pushes land in
double support, in single support and between them, lateral both ways and
forward; a push at time t lands inside the interval running at t, whose
replan then starts from the pushed state.
"""

import json
import os
import statistics
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PUSHES = ["6,0,0.3", "6,0,-0.3", "8.5,0,0.3", "11.3,0,-0.3", "9,0.3,0", "14.2,0,0.3"]
TAILS = ["reference", "periodic"]


def run(sbcd, push, tail):
    task = os.path.join(ROOT, "data", "tasks", "walk.json")
    result = subprocess.run(
        [sbcd, "mpc", task, "--replans", "24", "--max-iter", "3000",
         "--push", push, "--tail", tail, "--json"],
        capture_output=True, text=True)
    if result.returncode != 0 and not result.stdout.strip():
        # A run whose simulated state stops being finite still prints its summary.
        return None, result.stderr.strip().splitlines()[-1] if result.stderr else ""
    return json.loads(result.stdout), ""


def main():
    sbcd = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "target", "release", "sbcd")
    kept = {tail: 0 for tail in TAILS}
    medians = {tail: [] for tail in TAILS}
    for push in PUSHES:
        cells = []
        for tail in TAILS:
            summary, error = run(sbcd, push, tail)
            if summary is None:
                cells.append(f"{tail}: no summary ({error})")
                continue
            walking = not summary["fell"]
            kept[tail] += walking
            medians[tail].append(summary["median_iterations"])
            low, high = summary["com_height_range"]
            cells.append(
                f"{tail}: {'kept walking' if walking else 'FELL'}, "
                f"{summary['converged_replans']}/{len(summary['replans'])} converged, "
                f"median {summary['median_iterations']:g} iterations, CoM height {low:.3f}-{high:.3f} m")
        print(f"push {push}: " + "; ".join(cells), flush=True)
    for tail in TAILS:
        spread = medians[tail]
        print(f"{tail}: kept walking in {kept[tail]} of {len(PUSHES)} runs; median iterations per run "
              f"{min(spread):g}-{max(spread):g} (median {statistics.median(spread):g})")


if __name__ == "__main__":
    main()
