"""What logging every iteration costs a solve: paired runs of `sbcd solve`
without and with `--mcap`, alternating which goes first, and the solve
time (`solve_time_s` of `--json`, which includes the observer) of each;
besides, the CPU time (user + system, all threads) of each whole run.

    cargo build --release -p sbcd-cli
    python3 benches/mcap_overhead.py [--pairs P] [--task TASK] [--flags "..."] [path/to/sbcd]

Prints the per-pair overhead (logged / plain − 1), its median, mean and
range, the median solve times, the median extra CPU time of a logged run
(the writer thread's work included, whichever core it ran on), and the
log's size per iteration. `--flags`
adds arguments to the logged run only (e.g. `--log-compression none`).
The machine's load swings single runs by tens of per cent (a pair's spread
is ±25 % and more on a shared 2-core VM), so the median of many pairs is
the figure to compare: its standard error is about 1.25 σ / √P, some 2 %
for the 201 pairs that benches/report.py runs.
"""

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def cpu_seconds():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def solve(sbcd, task, extra):
    before = cpu_seconds()
    out = subprocess.run([sbcd, "solve", task, "--json", *extra],
                         capture_output=True, text=True, check=False)
    if out.returncode not in (0, 3):
        sys.exit(f"sbcd failed ({out.returncode}): {out.stderr[-2000:]}")
    result = json.loads(out.stdout)
    result["cpu_s"] = cpu_seconds() - before
    return result


def main():
    args = sys.argv[1:]
    pairs, task, flags = 21, os.path.join(ROOT, "data", "tasks", "walk.json"), []
    if "--pairs" in args:
        i = args.index("--pairs")
        pairs = int(args[i + 1])
        del args[i:i + 2]
    if "--task" in args:
        i = args.index("--task")
        task = os.path.abspath(args[i + 1])
        del args[i:i + 2]
    if "--flags" in args:
        i = args.index("--flags")
        flags = args[i + 1].split()
        del args[i:i + 2]
    sbcd = args[0] if args else os.path.join(ROOT, "target", "release", "sbcd")
    ratios, plain, logged, extra_cpu = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, "log.mcap")
        with_log = ["--mcap", log, "--force", *flags]
        solve(sbcd, task, [])  # warm the page cache
        for p in range(pairs):
            if p % 2 == 0:
                a = solve(sbcd, task, [])
                b = solve(sbcd, task, with_log)
            else:
                b = solve(sbcd, task, with_log)
                a = solve(sbcd, task, [])
            plain.append(a["solve_time_s"])
            logged.append(b["solve_time_s"])
            ratios.append(b["solve_time_s"] / a["solve_time_s"] - 1.0)
            extra_cpu.append(b["cpu_s"] - a["cpu_s"])
        size = os.path.getsize(log)
        iterations = b["iterations"] + 1
    pct = [100.0 * r for r in ratios]
    print("pairs:", " ".join(f"{x:+.1f}%" for x in pct))
    print(f"overhead over {pairs} pairs: median {statistics.median(pct):+.1f}%, "
          f"mean {statistics.mean(pct):+.1f}%, range {min(pct):+.1f}% to {max(pct):+.1f}%")
    print(f"median solve time: {1e3 * statistics.median(plain):.2f} ms plain, "
          f"{1e3 * statistics.median(logged):.2f} ms logged "
          f"({b['iterations']} iterations)")
    print(f"extra CPU time of a logged run: median {1e3 * statistics.median(extra_cpu):.2f} ms "
          f"({1e6 * statistics.median(extra_cpu) / iterations:.0f} µs per logged iteration; "
          f"rusage resolution is coarse, so use many pairs)")
    print(f"log: {size} bytes, {size / iterations / 1e3:.1f} kB per iteration "
          f"({iterations} iterations logged)")


if __name__ == "__main__":
    main()
