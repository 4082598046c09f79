"""Runs the closed loop of the seed's walk under a set of pushes, once per
tail guess, and prints which runs keep walking: a robustness check of the
replanning over where, when and which way the robot is pushed.

    cargo build --release -p sbcd-cli
    python3 benches/mpc_pushes.py [--max-iter N] [--task TASK] [--speed V]
                                  [--min-duration S] [--tails T1,T2]
                                  [--mpc-args "ARGS"] [path/to/sbcd]

Each run is `sbcd mpc TASK --replans 24 --max-iter N
--push AT_S,VX,VY --tail TAIL --json` (TASK by default
data/tasks/walk.json; `--min-duration S` runs a temporary copy of it whose
phases may be as short as S seconds, its `limits.duration[0]`): 24 replans, each solved to
convergence (or to its failure status) within N iterations (default 3000;
`sbcd mpc`'s own cap is 200). A run keeps walking when the CoM
height stays within 10 cm of nominal over the whole run. The pushes, V m/s
(default 0.3) lateral both ways and forward at 12 times from 5 to 14.2 s,
land in double support, in single support, early and late in an interval; a
push at time t lands inside the interval running at t, whose replan then
starts from the pushed state. `--tails` picks the tail guesses (default
reference,periodic); `--mpc-args` adds arguments to every run (e.g.
"--rti" or "--barrier schedule"). Two runs go at a time (the outcomes do
not depend on timing: no deadline is set).
"""

import concurrent.futures
import json
import os
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TIMES = [5.0, 6.0, 6.37, 7.74, 8.0, 8.5, 9.37, 10.74, 11.3, 12.37, 13.74, 14.2]


def pushes(speed):
    return [f"{t:g},{vx:g},{vy:g}" for t in TIMES
            for (vx, vy) in ((0, speed), (0, -speed), (speed, 0))]


def run(sbcd, task, push, tail, max_iter, extra):
    # At a rate, 24 s of walking (about as long as 24 replans once per interval).
    length = ["--duration", "24"] if "--rate" in extra else ["--replans", "24"]
    result = subprocess.run(
        [sbcd, "mpc", task, *length, "--max-iter", str(max_iter),
         "--push", push, "--tail", tail, "--json"] + extra,
        capture_output=True, text=True)
    if result.returncode != 0 and not result.stdout.strip():
        # A run whose simulated state stops being finite still prints its summary.
        return None, result.stderr.strip().splitlines()[-1] if result.stderr else ""
    return json.loads(result.stdout), ""


def main():
    args = sys.argv[1:]
    max_iter = 3000
    if "--max-iter" in args:
        i = args.index("--max-iter")
        max_iter = int(args[i + 1])
        del args[i:i + 2]
    task = os.path.join(ROOT, "data", "tasks", "walk.json")
    if "--task" in args:
        i = args.index("--task")
        task = os.path.abspath(args[i + 1])
        del args[i:i + 2]
    speed = 0.3
    if "--speed" in args:
        i = args.index("--speed")
        speed = float(args[i + 1])
        del args[i:i + 2]
    min_duration = None
    if "--min-duration" in args:
        i = args.index("--min-duration")
        min_duration = float(args[i + 1])
        del args[i:i + 2]
    tails = ["reference", "periodic"]
    if "--tails" in args:
        i = args.index("--tails")
        tails = args[i + 1].split(",")
        del args[i:i + 2]
    extra = []
    if "--mpc-args" in args:
        i = args.index("--mpc-args")
        extra = args[i + 1].split()
        del args[i:i + 2]
    sbcd = args[0] if args else os.path.join(ROOT, "target", "release", "sbcd")
    with tempfile.TemporaryDirectory() as scratch:
        if min_duration is not None:
            task = with_min_duration(task, min_duration, scratch)
        report(sbcd, task, pushes(speed), tails, max_iter, extra)


def with_min_duration(task, seconds, scratch):
    """A copy of `task` in `scratch` whose shortest phase is `seconds` (its
    robot file named by absolute path, so that the copy loads from anywhere)."""
    with open(task) as f:
        definition = json.load(f)
    robot = definition["robot"]
    if isinstance(robot, str):
        definition["robot"] = os.path.join(os.path.dirname(os.path.abspath(task)), robot)
    definition["limits"]["duration"][0] = seconds
    copy = os.path.join(scratch, os.path.basename(task))
    with open(copy, "w") as f:
        json.dump(definition, f)
    return copy


def phases_after_push(summary):
    """The lengths of the phase the push landed in and the next two, as run
    (s): between the starts of consecutive phases, from each replan's time
    less its phase clock; the phase ending at the push's own replan shows as
    the time it had run then."""
    replans = summary["replans"]
    pushed = next((i for i, r in enumerate(replans) if r["pushed"]), None)
    if pushed is None:
        return "none (no push)"
    starts = []
    for r in replans[max(pushed - 1, 0):]:
        start = r["time_s"] - r["time_into_interval_s"]
        if not starts or start - starts[-1] > 1e-6:
            starts.append(start)
    lengths = [b - a for a, b in zip(starts, starts[1:])][:3]
    return ", ".join(f"{x:.2f}" for x in lengths) + " s"


def report(sbcd, task, runs, tails, max_iter, extra):
    kept = {tail: 0 for tail in tails}
    medians = {tail: [] for tail in tails}
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        results = {(push, tail): pool.submit(run, sbcd, task, push, tail, max_iter, extra)
                   for push in runs for tail in tails}
    for push in runs:
        cells = []
        for tail in tails:
            summary, error = results[(push, tail)].result()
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
                f"median {summary['median_iterations']:g} iterations, CoM height {low:.3f}-{high:.3f} m, "
                f"phases after the push {phases_after_push(summary)}")
        print(f"push {push}: " + "; ".join(cells), flush=True)
    for tail in tails:
        spread = medians[tail]
        print(f"{tail}: kept walking in {kept[tail]} of {len(runs)} runs; median iterations per run "
              f"{min(spread):g}-{max(spread):g} (median {statistics.median(spread):g})")


if __name__ == "__main__":
    main()
