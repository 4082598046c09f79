"""Measures the project's benchmark figures and writes docs/benchmarks.md.

    cargo build --release -p sbcd-cli --features count-allocations
    python3 benches/report.py [--quick] [--out docs/benchmarks.md] [--section NAME ...]

Every figure comes from a command of this repository run here, and the page
gives, per figure, the command that measured it, with the date, the CPU,
the commit and the toolchain in its header. Sections (all by default):

- solves: cold solves of every task in data/tasks (iterations, time, trial
  points per iteration; the median of 5 solves, 1 with --quick), and the
  same with the rows inside the intervals on;
- iteration: `sbcd bench` on the benchmark problems and the seed tasks
  (time per iteration split into linearisation, backward and forward
  passes; allocations per iteration when built with count-allocations);
- variants: benches/walk_variants.py --long;
- ipopt: benches/ipopt_reference.py on the exported still and walk
  problems (rows as hard inequalities) from our default guess (IPOPT's
  default options, and its adaptive barrier update) and from our plan,
  beside our solve of the same file; then with the rows inside the
  intervals on (docs/problem.md, section 5), every task of data/tasks
  (walk, stairs and turn-90 with --quick) from our two-phase plan
  (examples/inside_intervals.rs --interior-rows --threshold-scale 100
  --out), its rows compared with ours there, and the walk from the
  reference guess. Needs casadi in the Python that runs
  this script (`pip install casadi==3.8.2`); without it the page's section
  is kept and a message says why;
- crocoddyl: benches/crocoddyl_side_by_side.py (needs `pip install
  crocoddyl`; skipped with a note when it cannot be imported);
- scaling: `sbcd bench --problem walk` at N = 24, 96, 768 with one and two
  threads (each pass over its time at N = 24, the trial points per
  iteration, and the peak resident memory of each horizon);
- mpc: `sbcd mpc` on the walk, 200 steady replans, and
  benches/mpc_pushes.py (36 pushes at 0.3 and at 0.5 m/s, periodic tail;
  skipped with --quick);
- rate: `sbcd mpc` on the walk for 24 s once per interval and at 10, 50
  and 100 Hz (and in real-time-iteration mode at 50 Hz), latencies also in
  walk iterations of the same run, and benches/mpc_pushes.py at 50 Hz;
- mcap: benches/mcap_overhead.py (what logging every iteration adds to
  the walk's solve);
- baseline: this build against an earlier one (`--baseline BINARY
  --baseline-label COMMIT`), alternated in the same run: the walk's and
  the LQR's iteration and its passes, the trot's and the gallop's solve
  per iteration, the walk at N = 768 over N = 24, the walk's linearisation
  on two threads over one at N = 96; and for every task in data/tasks,
  iterations and cost of both builds (and of this one on two threads);
  with --baseline-rev REV --baseline-scheme S also the walk, the trot
  and the gallop on the baseline's own problem (its files at REV, this
  build told the rotation scheme S they meant); skipped (the page's
  section kept) without --baseline;
- protobuf: `cargo bench --bench mcap_protobuf` (bytes per iteration of
  each topic of the walk's log, the well-known ones the SDK's protobuf
  messages and the solver's JSON, and the time of an iteration);
- live: benches/live_overhead.py (what serving the loop live with
  `sbcd mpc --live` adds to a replan, a client subscribed; needs
  `pip install websockets`, skipped with a note when it cannot be imported);
- python: benches/python_bench.py (the Python overhead of a warm replan,
  solve_many on 1 and 2 threads, Ray's overhead; needs `pip install
  ./crates/python [ray]`, skipped with a note when `sbcd` cannot be imported).

With --section, only the named sections of the existing page are replaced.
The solves section also rewrites the scenes table of README.md (between its
`scenes:begin` and `scenes:end` markers).

A shared machine's timings swing: the comparisons with IPOPT and Crocoddyl
are measured side by side in the same run, and their ratios are the figures
to read.
"""

import argparse
import atexit
import datetime
import glob
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SBCD = os.path.join(ROOT, "target", "release", "sbcd")


def run(args, check=True):
    """Runs a command from the repository root; its stdout as text."""
    done = subprocess.run(args, cwd=ROOT, capture_output=True, text=True)
    if check and done.returncode not in (0, 3):
        sys.exit(f"{' '.join(args)} exited with {done.returncode}: {done.stderr.strip()[-500:]}")
    return done.stdout


def sbcd_json(*args):
    return json.loads(run([SBCD, *args, "--json"]))


def machine():
    cpu = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    cores = os.cpu_count()
    commit = run(["git", "rev-parse", "--short", "HEAD"]).strip()
    dirty = run(["git", "status", "--porcelain", "--untracked-files=no"]).strip()
    rustc = run(["rustc", "--version"]).strip()
    return {
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "cpu": f"{cpu}, {cores} cores",
        "commit": commit + (" (with uncommitted changes)" if dirty else ""),
        "rustc": rustc,
        "os": platform.platform(),
    }


def table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def ms(seconds):
    return f"{seconds * 1e3:.2f}"


SCENE_TARGETS = {"backflip": (150, None)}  # iterations, ms; the others: 60, 50
README_LEFT_OUT = ("still", "walk-100")  # in docs/benchmarks.md only
README = os.path.join(ROOT, "README.md")


def section_solves(quick):
    repeats = 1 if quick else 5
    rows, scenes, inside = [], [], []
    for path in sorted(glob.glob(os.path.join(ROOT, "data", "tasks", "*.json"))):
        name = os.path.relpath(path, ROOT)
        runs = [sbcd_json("solve", name) for _ in range(repeats)]
        r = runs[0]
        solve = statistics.median(x["solve_time_s"] for x in runs)
        on = [sbcd_json("solve", name, "--interior-rows", "on") for _ in range(repeats)]
        on_solve = statistics.median(x["solve_time_s"] for x in on)
        its = (r["iterations"], on[0]["iterations"])
        per = (solve / max(its[0], 1), on_solve / max(its[1], 1))
        inside.append([f"`{name}`", on[0]["status"], f"{its[1]} ({its[1] / its[0]:.2f}×)",
                       f"{ms(on_solve)} ({on_solve / solve:.1f}×)",
                       f"{ms(per[1])} ({per[1] / per[0]:.1f}×)",
                       f"{on[0]['trials'] / max(its[1], 1):.2f}", f"{on[0]['cost']:.6g}",
                       "yes" if its[1] <= 1.5 * its[0] else "**no**"])
        stem = os.path.splitext(os.path.basename(name))[0]
        max_its, max_ms = SCENE_TARGETS.get(stem, (60, 50))
        met = r["status"] == "converged" and r["iterations"] <= max_its and (
            max_ms is None or solve * 1e3 <= max_ms)
        rows.append([
            f"`{name}`", r["status"], r["iterations"], ms(solve), "yes" if met else "**no**",
            ms(solve / max(r["iterations"], 1)),
            f"{r['trials'] / max(r['iterations'], 1):.2f}", f"{r['cost']:.6g}",
            f"{r['max_gap']:.1e}", f"{r['min_constraint']:.1e}",
        ])
        scenes.append(name)
    write_readme_scenes(scenes)
    text = ("Cold solves from each task's default guess (the reference, with its "
            "initial state), interior-point mode unless the task says otherwise, one "
            f"thread; time is the median of {repeats} solve(s). Command: "
            "`sbcd solve TASK --json`. Targets: ≤ 60 iterations and ≤ 50 ms, the "
            "backflip ≤ 150 iterations.\n\n")
    text += table(
        ["task", "status", "iterations", "solve [ms]", "on target", "per iteration [ms]",
         "trial points per iteration", "J", "largest gap", "smallest row"], rows)
    text += ("\n\n**With the rows inside the intervals** (docs/problem.md, section 5; the "
             "solver settings the problem gives them: one solve, the rows entering at the "
             "second barrier stage): `sbcd solve TASK --interior-rows on --json`, the same "
             "medians, each figure over the same task's above in brackets; issue 29's "
             "target is at most 1.5× the iterations.\n\n")
    return text + table(
        ["task", "status", "iterations", "solve [ms]", "per iteration [ms]",
         "trial points per iteration", "J", "within 1.5× the iterations"], inside)


def write_readme_scenes(scenes):
    """Rewrites README.md's scenes table (between its markers): each scene,
    its robot and its picture; the figures stay in docs/benchmarks.md."""
    with open(README) as f:
        text = f.read()
    begin, end = "<!-- scenes:begin -->", "<!-- scenes:end -->"
    if begin not in text or end not in text:
        return
    rows = []
    for name in scenes:
        stem = os.path.splitext(os.path.basename(name))[0]
        if stem in README_LEFT_OUT:
            continue
        with open(os.path.join(ROOT, name)) as f:
            robot = os.path.splitext(os.path.basename(json.load(f)["robot"]))[0]
        picture = f"docs/pictures/{stem}.png"
        shown = (f'<img src="{picture}" width="240">'
                 if os.path.exists(os.path.join(ROOT, picture)) else "")
        rows.append([f"`{stem}`", robot, shown])
    body = ("\nIterations, solve times and their targets: "
            "[docs/benchmarks.md](docs/benchmarks.md), \"Cold solves\".\n\n"
            + table(["scene", "robot", "plan"], rows) + "\n")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    with open(README, "w") as f:
        f.write(head + begin + body + end + tail)


def section_iteration(quick):
    repeats = "3" if quick else "10"
    bench = sbcd_json("bench", "--repeats", repeats)
    peak = bench["peak"]
    rows = []
    for r in bench["results"]:
        alloc = r.get("allocations_per_iteration")
        avx512 = r.get("backward_fraction_of_avx512_peak")
        rows.append([
            r["problem"], r["horizon"], r["iterations"], ms(r["time_per_iteration_s"]),
            ms(r["linearize_s"]), ms(r["backward_s"]), ms(r["forward_s"]),
            f"{r['trials_per_iteration']:.2f}",
            "not counted" if alloc is None else f"{alloc:.2f}",
            f"{r['backward_flops_dense'] * 1e-6:.2f} / {r['backward_flops_structural'] * 1e-6:.2f}",
            f"{r['backward_gflops_dense']:.1f}",
            f"{100 * r['backward_fraction_of_avx2_peak']:.0f} %",
            "—" if avx512 is None else f"{100 * avx512:.0f} %",
        ])
    avx512 = peak.get("avx512_gflops")
    text = ("Time per iteration, one thread, the median over "
            f"{repeats} solves after a warm-up solve. Command: "
            f"`sbcd bench --repeats {repeats} --json` (allocations are counted by a "
            "build with `--features count-allocations`). A backward pass is "
            "counted in flops as a square-root Riccati factorisation does its work, "
            "(n+m)·n² + (n+m)²·(n+g) + (n+m)³/3 per knot with n = ndx, m = nu and g "
            "constraint rows (dense; and over the non-zeros of F and of the rows at the "
            "plan, `sbcd_solver::benchmarks::riccati_flops`); its rate is the dense count "
            "over the time per pass, also as a fraction of the core's fused multiply-add "
            f"peak measured in the same run: {peak['avx2_gflops']:.1f} Gflop/s on 4 lanes "
            f"({peak['isa_256']}), "
            + ("not measured on 8 lanes" if avx512 is None else
               f"{avx512:.1f} Gflop/s on 8 lanes (AVX-512)")
            + (f"; the dense kernels ran on the {peak['kernel_path']} path, chosen "
               "from the CPU at run time" if "kernel_path" in peak else "") + ".\n\n")
    return text + table(
        ["problem", "N", "iterations", "per iteration [ms]", "linearise [ms]",
         "backward [ms]", "forward [ms]", "trial points", "allocations",
         "backward Mflop, dense / non-zero", "backward Gflop/s (dense)",
         "of AVX2 peak", "of AVX-512 peak"], rows)


def section_variants(quick):
    args = [sys.executable, "benches/walk_variants.py", "--json"]
    if not quick:
        args.insert(2, "--long")
    r = json.loads(run(args))
    text = ("Walk variants: rotation sub-steps 10–20, 8–16 steps, step lengths "
            "0.15–0.25 m" + ("" if quick else ", and 8 walks of 50 and 100 steps") +
            f". Command: `python3 {' '.join(args[1:])}`.\n\n")
    return text + table(
        ["variants", "converged", "median iterations", "min", "max",
         "trial points per iteration", "total solve time [s]"],
        [[r["variants"], r["converged"], r["median_iterations"], r["min_iterations"],
          r["max_iterations"], f"{r['trials_per_iteration']:.2f}", f"{r['solve_time_s']:.2f}"]])


def casadi_missing():
    """Why the IPOPT reference cannot run here, or None."""
    try:
        import casadi  # noqa: F401
    except ImportError as e:
        return (f"casadi cannot be imported by {sys.executable} ({e}): run this script "
                "with a Python that has it (`python3 -m venv V && V/bin/pip install "
                "casadi==3.8.2 numpy`, then `V/bin/python benches/report.py --section ipopt`)")
    return None


def ipopt_json(*args):
    return json.loads(run([sys.executable, "benches/ipopt_reference.py", *args, "--json"]))


INSIDE_QUICK = ("walk", "stairs", "turn-90")
# Left out of the table with the rows inside the intervals, for time: the
# walk's phases repeated to 200 intervals.
INSIDE_LEFT_OUT = ("walk-100",)
# IPOPT's iteration cap from the reference guess with these rows (a status
# says when it is reached).
INSIDE_REFERENCE_MAX_ITER = 300
INSIDE_COMMAND = ["cargo", "run", "--release", "--quiet", "--example", "inside_intervals",
                  "--", "--interior-rows", "--threshold-scale", "100"]


def two_phase_plans(tasks, out_dir):
    """Our two-phase plans with the rows inside the intervals: per task,
    (status, iterations "a + b", J) from the example's table; it writes the
    problems, plans and rows into out_dir."""
    text = run(INSIDE_COMMAND + ["--out", out_dir] + [f"data/tasks/{t}.json" for t in tasks])
    plans, columns = {}, None
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells[:1] == ["task"]:
            # By the header's names: the example's columns have moved before.
            columns = {name: i for i, name in enumerate(cells)}
        elif columns and len(cells) == len(columns) and cells[0].startswith("`"):
            plans[cells[0].strip("`")] = (cells[columns["status"]], cells[columns["iterations"]],
                                          float(cells[columns["J"]]))
    return plans


def inside_violation(inside):
    """The largest violation of the rows inside the intervals, by kind."""
    if not inside:
        return "—"
    parts = []
    if "hull_friction" in inside:
        parts.append(f"cone {inside['hull_friction']['violation_N']:.1e} N")
    for kind, label in (("hull_moment", "moments"), ("box", "box"), ("extent_at_end", "extent")):
        if kind in inside:
            parts.append(f"{label} {inside[kind]['violation']:.1e} m")
    return ", ".join(parts)


def section_ipopt(quick):
    missing = casadi_missing()
    if missing:
        print(f"ipopt: {missing}; the page's section is kept as it is", file=sys.stderr)
        return None
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for task in ("still", "walk"):
            problem = os.path.join(tmp, f"{task}-problem.json")
            solution = os.path.join(tmp, f"{task}-solution.json")
            sbcd_json("solve", f"data/tasks/{task}.json", "--export-problem", problem,
                      "--out", solution, "--force")
            # Our solve of the exported file, the same problem IPOPT gets.
            again = sbcd_json("solve", problem)
            runs = [("reference", []), ("reference", ["--ipopt-option", "mu_strategy=adaptive"]),
                    ("solution", [])]
            for init, options in runs:
                r = ipopt_json(problem, "--solution", solution, "--init", init, *options)
                ipopt = r["ipopt"]
                wall = ipopt["t_wall_s"]
                relative = (again["cost"] - r["J"]) / max(abs(r["J"]), 1e-12)
                rows.append([
                    task, init + (" (adaptive μ)" if options else ""), ipopt["status"],
                    ipopt["iterations"], ms(wall), f"{r['J']:.8g}",
                    f"{again['iterations']} its, {ms(again['solve_time_s'])} ms",
                    f"{again['cost']:.8g}", f"{relative:+.1e}",
                    f"{wall / again['solve_time_s']:.0f}×" if init == "reference" else "—",
                ])
        inside = inside_rows(quick, tmp)
    text = ("CasADi + IPOPT (exact Hessians, the constrained problem with the rows "
            "as hard inequalities) on the exported problem file, beside our solve "
            "of the same file in the same run. Commands: `sbcd solve data/tasks/TASK.json "
            "--export-problem P --out S`, `python3 benches/ipopt_reference.py P "
            "--solution S --init reference|solution --json`, `sbcd solve P --json`.\n\n")
    return text + table(
        ["task", "IPOPT start", "IPOPT status", "IPOPT iterations", "IPOPT wall [ms]",
         "IPOPT J", "ours (same file)", "our J", "our J − IPOPT's (relative)",
         "IPOPT / ours (time)"], rows) + "\n\n" + inside


def inside_rows(quick, tmp):
    """IPOPT with the rows inside the intervals as hard rows, from our
    two-phase plan of every task (and from the reference guess)."""
    tasks = INSIDE_QUICK if quick else sorted(
        os.path.basename(p)[:-5] for p in glob.glob(os.path.join(ROOT, "data/tasks/*.json"))
        if os.path.basename(p)[:-5] not in INSIDE_LEFT_OUT)
    plans = two_phase_plans(tasks, tmp)
    rows = []
    for task in tasks:
        if task not in plans:
            sys.exit(f"examples/inside_intervals.rs printed no row for {task} "
                     "(its task name must be its file's stem)")
        status, iterations, j_ours = plans[task]
        prefix = os.path.join(tmp, task)
        starts = [("our plan", "solution")]
        if task == "walk":
            starts.append(("reference guess", "reference"))
        for label, init in starts:
            cap = ["--max-iter", str(INSIDE_REFERENCE_MAX_ITER)] if init == "reference" else []
            r = ipopt_json(f"{prefix}-problem.json", "--solution", f"{prefix}-solution.json",
                           "--rows-at", f"{prefix}-rows.json", "--init", init, *cap)
            ipopt, check = r["ipopt"], r["rows_check"]
            unmatched = len(check["only_rust"]) + len(check["only_here"])
            rows.append([
                task, f"{status}, {iterations} its", f"{j_ours:.6f}", label, ipopt["status"],
                ipopt["iterations"], f"{ipopt['t_wall_s']:.1f}", f"{r['J']:.6f}",
                f"{r['ours']['rel_J_difference']:+.1e}", inside_violation(r["inside"]),
                f"{check['max_rel_difference']:.1e} ({check['compared']} rows"
                + (f", {unmatched} unmatched" if unmatched else "") + ")",
            ])
    text = ("**With the rows inside the intervals** (docs/problem.md, section 5: the "
            "wrench rows at the 2K = 4 hull points in units of m g, the box at M = 16 "
            "samples, the extent at the interval's end), as hard rows in IPOPT, written "
            "by the script from the document. Our plan is the two-phase solve (the "
            "problem without these rows, then with them from that plan, barrier "
            "threshold × 100): `cargo run --release --example inside_intervals -- "
            "--interior-rows --threshold-scale 100 --out DIR TASK…`, which writes each "
            "task's problem (`interior_rows: true`), plan and rows; then `python3 "
            "benches/ipopt_reference.py DIR/NAME-problem.json --solution "
            "DIR/NAME-solution.json --rows-at DIR/NAME-rows.json --init "
            "solution|reference --json`. *Rows vs Rust*: the script's rows against "
            "ours at our plan, the largest difference relative to max(1, |g|). "
            "*Violation*: the largest of the rows inside the intervals at IPOPT's "
            "end (the cone's in N, the others in m; 0 = every row holds). From the "
            f"reference guess IPOPT stops at {INSIDE_REFERENCE_MAX_ITER} iterations. "
            + ", ".join(INSIDE_LEFT_OUT) + " is left out for time (the walk's phases "
            "repeated to 200 intervals).\n\n")
    return text + table(
        ["task", "ours (two-phase)", "our J", "IPOPT start", "IPOPT status",
         "IPOPT iterations", "IPOPT wall [s]", "IPOPT J", "IPOPT J − ours (relative)",
         "violation inside the intervals", "rows vs Rust"], rows)


def section_crocoddyl(quick):
    try:
        import crocoddyl  # noqa: F401
    except ImportError:
        return "Skipped: `crocoddyl` is not installed (`pip install crocoddyl`)."
    args = [sys.executable, "benches/crocoddyl_side_by_side.py", "--rounds", "3" if quick else "10"]
    out = run(args)
    return (f"Command: `python3 {' '.join(args[1:])}` (its own output, verbatim).\n\n"
            "```text\n" + out.strip() + "\n```")


def peak_resident_kib(args):
    """The largest resident set (KiB) of one run of `args`, read from its
    /proc/PID/status while it runs (`VmHWM`: the exec'd program's own, where
    the rusage of a forked child counts the forking Python's too); None
    without /proc."""
    child = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    peak = None
    while child.poll() is None:
        try:
            with open(f"/proc/{child.pid}/status") as f:
                for line in f:
                    if line.startswith("VmHWM:"):
                        peak = max(peak or 0, int(line.split()[1]))
        except OSError:
            pass
        time.sleep(0.005)
    if child.returncode not in (0, 3):
        sys.exit(f"{' '.join(args)} exited with {child.returncode}")
    return peak


def section_scaling(quick):
    horizons = [24, 96, 768]
    results = sbcd_json("bench", "--problem", "walk", "--horizon", ",".join(map(str, horizons)),
                        "--threads", "1,2", "--repeats", "3", "--max-iter", "5")["results"]
    base = {r["threads"]: r for r in results if r["horizon"] == 24}
    passes = ("time_per_iteration_s", "linearize_s", "backward_s", "forward_s")
    rows = []
    for r in results:
        b = base[r["threads"]]
        scale = [f"{r[k] / b[k]:.1f}" for k in passes]
        rows.append([r["horizon"], r["threads"], ms(r["time_per_iteration_s"]),
                     ms(r["linearize_s"]), ms(r["backward_s"]), ms(r["forward_s"]),
                     f"{r['trials_per_iteration']:.2f}", " / ".join(scale)])
    # The memory each horizon's solver and problem hold: the peak resident
    # set of one horizon's benchmark.
    resident = {n: peak_resident_kib([SBCD, "bench", "--problem", "walk", "--horizon", str(n),
                                      "--repeats", "3", "--max-iter", "5"])
                for n in horizons}
    memory = ""
    if None not in resident.values():
        per_knot = (resident[768] - resident[24]) / (768 - 24)
        memory = (" Peak resident memory of one horizon's benchmark: "
                  + ", ".join(f"{resident[n] / 1024:.1f} MB at N = {n}" for n in horizons)
                  + f", {per_knot:.0f} kB more per knot.")
    text = ("The walk's iteration at longer horizons (5 iterations per solve, median "
            "of 3 solves). Command: `sbcd bench --problem walk --horizon 24,96,768 "
            "--threads 1,2 --repeats 3 --max-iter 5 --json`. The last column is each "
            "figure over the same figure at N = 24 (iteration / linearise / backward / "
            "forward); linear is N / 24 (4.0 and 32.0)." + memory + "\n\n")
    return text + table(["N", "threads", "per iteration [ms]", "linearise [ms]",
                         "backward [ms]", "forward [ms]", "trial points per iteration",
                         "t(N) / t(24): iteration / linearise / backward / forward"], rows)


def section_mpc(quick):
    replans = 48 if quick else 200
    rounds = 1 if quick else 5
    modes = [("chord test, full dual step (the default)", []),
             ("`--no-full-dual-step`", ["--no-full-dual-step"]),
             ("`--no-chord-test`", ["--no-chord-test"])]
    runs = {name: [] for name, _ in modes}
    # Interleaved rounds: this VM runs in fast and slow spells of seconds,
    # which a run of 0.5 s rarely straddles; the rounds sample both.
    for _ in range(rounds):
        for name, extra in modes:
            runs[name].append(sbcd_json("mpc", "data/tasks/walk.json",
                                        "--replans", str(replans), *extra))
    rows = []
    for name, _ in modes:
        rs = runs[name]
        its = sorted(x["iterations"] for x in rs[0]["replans"])
        p95 = its[min(len(its) - 1, int(0.95 * len(its)))]
        low, high = rs[0]["com_height_range"]
        medians = sorted(r["median_latency_s"] for r in rs)
        maxima = sorted(r["max_latency_s"] for r in rs)
        rows.append([name, f"{rs[0]['converged_replans']}/{len(rs[0]['replans'])}",
                     f"{rs[0]['median_iterations']:g}, {p95}, {its[-1]}",
                     f"{ms(statistics.median(medians))} ({ms(medians[0])}–{ms(medians[-1])})",
                     f"{ms(statistics.median(maxima))} ({ms(maxima[0])}–{ms(maxima[-1])})",
                     f"{low:.4f}–{high:.4f}"])
    cold = runs[modes[0][0]][0]["cold_solve"]
    text = (f"Steady walking, {replans} warm replans on the RK4 plant, {rounds} runs of each "
            f"mode in turn. Command: `sbcd mpc data/tasks/walk.json --replans {replans} "
            f"--json [--no-full-dual-step | --no-chord-test]`. Latency: the median over runs of each run's median "
            f"and of each run's largest (their ranges: a VM stall of a few ms shows as one run's outlier). Cold solve, with its terminal rounds: "
            f"{cold['iterations']} iterations, {ms(cold['solve_time_s'])} ms.\n\n")
    text += table(["mode", "converged", "iterations: median, p95, max",
                   "median latency [ms]", "max latency [ms]", "CoM height [m]"], rows)
    if quick:
        return text
    for mode, extra in (("converged", []),
                        ("converged, damped dual step", ["--mpc-args", "--no-full-dual-step"]),
                        ("converged, phases down to 0.2 s (the seed's: 0.4 s)",
                         ["--min-duration", "0.2"]),
                        ("real-time iteration", ["--mpc-args", "--rti"])):
        for speed in ("0.3", "0.5"):
            args = [sys.executable, "benches/mpc_pushes.py", "--tails", "periodic",
                    "--speed", speed, *extra]
            summary = run(args).strip().splitlines()[-1]
            shown = " ".join(a if " " not in a else f'"{a}"' for a in args[1:])
            text += f"\n\nPushes of {speed} m/s, {mode}: `python3 {shown}`: {summary}."
    return text


def section_rate(quick):
    seconds = "6" if quick else "24"
    iteration = sbcd_json("bench", "--problem", "walk", "--repeats", "3")["results"][0]
    per_iteration = iteration["time_per_iteration_s"]
    modes = [("once per interval", []), ("10 Hz", ["--rate", "10"]),
             ("50 Hz", ["--rate", "50"]), ("100 Hz", ["--rate", "100"]),
             ("50 Hz, real-time iteration", ["--rate", "50", "--rti"]),
             ("50 Hz, running-input weight 1e4", ["--rate", "50", "--running-input-weight", "1e4"]),
             ("50 Hz, no running-input weight", ["--rate", "50", "--running-input-weight", "0"])]
    rows = []
    for name, extra in modes:
        r = sbcd_json("mpc", "data/tasks/walk.json", "--duration", seconds, *extra)
        its, lat = r["iterations"], r["latency_s"]
        low, high = r["com_height_range"]
        rows.append([name, f"{r['converged_replans']}/{len(r['replans'])}", r["phases_finished"],
                     f"{r['distance_x']:.3f}",
                     f"{its['median']:g}, {its['p99']:g}, {its['max']:g}",
                     f"{ms(lat['median'])}, {ms(lat['p99'])}",
                     f"{lat['median'] / per_iteration:.2f}, {lat['p99'] / per_iteration:.2f}",
                     f"{low:.4f}–{high:.4f}"])
    text = (f"{seconds} s of steady walking on the RK4 plant at each replan schedule, one thread. "
            f"Command: `sbcd mpc data/tasks/walk.json --duration {seconds} [--rate HZ] [--rti] --json`. "
            f"Latencies also as multiples of one walk iteration measured in the same run "
            f"(`sbcd bench --problem walk --repeats 3`: {ms(per_iteration)} ms).\n\n")
    text += table(["schedule", "converged", "phases finished", "CoM x travelled [m]",
                   "iterations: median, p99, max", "latency median, p99 [ms]",
                   "latency in iterations: median, p99", "CoM height [m]"], rows)
    if quick:
        return text
    for mode, extra in (("converged", ["--mpc-args", "--rate 50"]),
                        ("real-time iteration", ["--mpc-args", "--rate 50 --rti"])):
        for speed in ("0.3", "0.5"):
            args = [sys.executable, "benches/mpc_pushes.py", "--tails", "periodic",
                    "--speed", speed, *extra]
            out = run(args).strip().splitlines()
            shown = " ".join(a if " " not in a else f'"{a}"' for a in args[1:])
            text += f"\n\nPushes of {speed} m/s at 50 Hz, {mode}: `python3 {shown}`: {out[-1]}."
            if speed == "0.5" and mode == "converged":
                text += "\n\nPhase lengths after each push (s):\n\n```text\n"
                text += "\n".join(line.split(": ", 1)[0] + ": " + line.rsplit("phases after the push ", 1)[-1]
                                   for line in out[:-1] if "phases after the push" in line)
                text += "\n```"
    return text


def section_mcap(quick):
    args = [sys.executable, "benches/mcap_overhead.py", "--pairs", "21" if quick else "201"]
    before = BASELINE["binary"]
    if not before:
        out = run(args).strip().splitlines()
        return (f"Command: `python3 {' '.join(args[1:])}` (paired solves of the walk with and "
                "without `--mcap`, alternating; its output without the per-pair line).\n\n"
                "```text\n" + "\n".join(line for line in out if not line.startswith("pairs:"))
                + "\n```")
    # With a baseline: this build and the baseline, run interleaved twice.
    label = BASELINE["label"] or before
    blocks = []
    for name, binary in [("this build", SBCD), (label, before)] * 2:
        out = run(args + [binary]).strip().splitlines()
        blocks.append(f"== {name}\n" + "\n".join(l for l in out if not l.startswith("pairs:")))
    return (f"Command: `python3 {' '.join(args[1:])} SBCD` (paired solves of the walk with and "
            "without `--mcap`, alternating; its output without the per-pair line), run four "
            f"times interleaved, this build's binary and {label}'s, in the order this, before, "
            "this, before.\n\n```text\n" + "\n".join(blocks) + "\n```")


def section_protobuf(quick):
    args = ["cargo", "bench", "--bench", "mcap_protobuf"]
    out = run(args).strip().splitlines()
    text = (f"Command: `{' '.join(args)}` (the walk's iterations logged by the inline "
            "observer: the three topics with a well-known schema as the Foxglove SDK's "
            "protobuf messages, the two custom ones as JSON; benches/mcap_protobuf.rs says "
            "what each time covers).\n\n```text\n" + "\n".join(out) + "\n```")
    before = BASELINE["protobuf_bench"]
    if before:
        # The same bench built at an earlier commit (all JSON), run right after.
        out = run([before]).strip().splitlines()
        label = BASELINE["label"] or before
        text += (f"\n\nThe same bench at {label} (every topic hand-written JSON; it printed "
                 "the protobuf sizes it would have), run right after:\n\n```text\n"
                 + "\n".join(out) + "\n```")
    return text


def section_live(quick):
    try:
        import websockets  # noqa: F401
    except ImportError:
        return "Skipped: the `websockets` package is not installed (`pip install websockets`)."
    args = [sys.executable, "benches/live_overhead.py", "--pairs", "5" if quick else "11"]
    out = run(args).strip().splitlines()
    paced = [sys.executable, "benches/live_overhead.py", "--pairs", "1" if quick else "3",
             "--flags", "--real-time"]
    paced_out = run(paced).strip().splitlines()
    return (f"Command: `python3 {' '.join(args[1:])}` (paired `sbcd mpc data/tasks/walk.json "
            "--duration 24 --rate 50 --json` runs without and with `--live 127.0.0.1:0` and a "
            "subscribed client, alternating; the median replan latency of each run; the loop runs "
            "as fast as it can, and the server serves one plan per 16.7 ms at most, on average).\n\n"
            "```text\n" + "\n".join(out) + "\n```\n\n"
            f"In real time, as a controller runs (`python3 {' '.join(paced[1:3])} "
            f"{paced[3]} --flags --real-time`: every plan at 50 Hz is served; its summary lines):\n\n"
            "```text\n" + "\n".join(paced_out[-2:]) + "\n```")


def section_python(quick):
    try:
        import sbcd  # noqa: F401
    except ImportError:
        return "Skipped: the `sbcd` package is not installed (`pip install ./crates/python`)."
    args = [sys.executable, "benches/python_bench.py", "--json", "--repeats", "1" if quick else "7"]
    r = json.loads(run(args))
    replan, batch, ray = r["replan"], r["solve_many"], r["ray"]
    rows = [
        ["warm replan, Python over Rust (median, p90)",
         f"{replan['overhead_median_us']:.1f} µs, {replan['overhead_p90_us']:.1f} µs",
         f"over {replan['rust_latency_median_ms']:.2f} ms in Rust, {replan['replans']} replans; "
         f"`input_now` {replan['input_now_median_us']:.1f} µs"],
        [f"solve_many, {batch['plans']} walk variants, 1 → 2 threads",
         f"×{batch['speed_up']:.2f}",
         f"{batch['one_thread_s']:.3f} s → {batch['two_threads_s']:.3f} s, "
         f"{batch['converged']} converged, median {batch['iterations_median']} iterations"],
        ["the machine's ceiling: two spinning processes, one after the other → at once",
         f"×{r['ceiling']['speed_up']:.2f}",
         "pure-Python loops, in turn with the row above; below 2 when a neighbour takes CPU"],
    ]
    if "skipped" in ray:
        rows.append(["Ray, 2 local CPUs", "skipped", ray["skipped"]])
    else:
        rows.append(["Ray, 2 local CPUs, over solve_many on 2 threads",
                     f"{ray['overhead_per_plan_ms']:.2f} ms per plan",
                     f"{ray['wall_s']:.3f} s for {ray['plans']} plans; start-up {ray['start_up_s']:.1f} s"])
    return (f"Command: `python3 {' '.join(args[1:])}`.\n\n"
            + table(["what", "figure", "details"], rows))


BASELINE = {"binary": None, "label": None, "protobuf_bench": None, "rev": None, "scheme": None}


def alternated(binary_args, rounds):
    """Runs each (name, argv) in turn, `rounds` times; the JSON outputs per name."""
    out = {name: [] for name, _ in binary_args}
    for _ in range(rounds):
        for name, argv in binary_args:
            out[name].append(json.loads(run(argv)))
    return out


def baseline_tasks(rev, scheme):
    """The baseline's own trot and gallop task files and their robot (at
    `rev`) for the baseline, and the same with `model.rotation_scheme`
    = `scheme` for this build, which reads a version-2 file without one as
    midpoint; and the sub-steps of the baseline's walk. In a temporary
    directory."""
    out = {"dir": tempfile.mkdtemp(prefix="sbcd-baseline-tasks-")}
    atexit.register(shutil.rmtree, out["dir"], True)
    for task in ("trot", "gallop", "walk"):
        d = json.loads(run(["git", "show", f"{rev}:data/tasks/{task}.json"]))
        if task == "walk":
            out["walk_substeps"] = d["model"]["rotation_substeps"]
            continue
        robot = os.path.normpath(os.path.join("data", "tasks", d["robot"]))
        d["robot"] = os.path.join(out["dir"], os.path.basename(robot))
        with open(d["robot"], "w") as f:
            f.write(run(["git", "show", f"{rev}:{robot}"]))
        paths = []
        for name, model in ((f"{task}-baseline.json", d["model"]),
                            (f"{task}.json", {**d["model"], "rotation_scheme": scheme})):
            path = os.path.join(out["dir"], name)
            with open(path, "w") as f:
                json.dump({**d, "model": model}, f)
            paths.append(path)
        out[task] = paths
    return out


def section_baseline(quick):
    base = BASELINE["binary"]
    if base is None:
        return None
    label = BASELINE["label"] or base
    rounds = 3 if quick else 16
    rows = []

    def ratio_row(what, command, pick, outs, fmt=ms):
        b = [pick(o) for o in outs["base"]]
        n = [pick(o) for o in outs["new"]]
        ratios = [x / y for x, y in zip(n, b)]
        rows.append([what, f"`{command}`", fmt(statistics.median(b)), fmt(statistics.median(n)),
                     f"{statistics.median(ratios):.2f} ({min(ratios):.2f}–{max(ratios):.2f})"])

    def both(args):
        return alternated([("base", [base, *args, "--json"]), ("new", [SBCD, *args, "--json"])],
                          rounds)

    def result(o, horizon=None, threads=1):
        return next(r for r in o["results"]
                    if (horizon is None or r["horizon"] == horizon) and r["threads"] == threads)

    def pass_rows(name, outs, command, keys):
        for key, what in keys:
            ratio_row(f"{name}: {what} [ms]", command, lambda o, k=key: result(o)[k], outs)

    passes = (("time_per_iteration_s", "per iteration"), ("linearize_s", "linearise"),
              ("backward_s", "backward"), ("forward_s", "forward"),
              ("backward_per_pass_s", "backward per pass"))
    for problem in ("walk", "lqr"):
        args = ["bench", "--problem", problem, "--repeats", "10"]
        keys = [p for p in passes if problem == "walk" or p[0] not in ("linearize_s", "forward_s")]
        pass_rows(problem, both(args), "sbcd " + " ".join(args), keys)
    rev, scheme = BASELINE["rev"], BASELINE["scheme"]
    own = baseline_tasks(rev, scheme) if rev and scheme else None
    if own:
        # The baseline's own problem: its seed walk's sub-steps and its task
        # files, this build told the rotation scheme the baseline had.
        same = ["--rotation-scheme", scheme, "--rotation-substeps", str(own["walk_substeps"])]
        args = ["bench", "--problem", "walk", "--repeats", "10"]
        outs = alternated([("base", [base, *args, "--json"]),
                           ("new", [SBCD, *args, *same, "--json"])], rounds)
        pass_rows(f"walk, the baseline's problem (this build: {' '.join(same)})", outs,
                  "sbcd " + " ".join(args),
                  passes + (("forward_per_trial_s", "forward per trial point"),))
    for task in ("trot", "gallop"):
        args = ["solve", f"data/tasks/{task}.json"]
        # Today's file, where the baseline reads it.
        if run([base, *args, "--json"], check=False).strip():
            outs = both(args)
            ratio_row(f"{task}: per iteration [ms]", "sbcd " + " ".join(args),
                      lambda o: o["time_per_iteration_s"], outs)
        if own:
            outs = alternated([("base", [base, "solve", own[task][0], "--json"]),
                               ("new", [SBCD, "solve", own[task][1], "--json"])], rounds)
            its = (outs["base"][0]["iterations"], outs["new"][0]["iterations"])
            ratio_row(f"{task}, the baseline's task file at {rev} ({its[0]} / {its[1]} "
                      "iterations): per iteration [ms]", f"sbcd solve {task}.json",
                      lambda o: o["time_per_iteration_s"], outs)
    args = ["bench", "--problem", "walk", "--horizon", "24,768", "--repeats", "3", "--max-iter", "5"]
    outs = both(args)
    ratio_row("walk: t(768) / t(24)", "sbcd " + " ".join(args),
              lambda o: result(o, 768)["time_per_iteration_s"] / result(o, 24)["time_per_iteration_s"],
              outs, fmt=lambda v: f"{v:.1f}")
    args = ["bench", "--problem", "walk", "--horizon", "96", "--threads", "1,2", "--repeats", "3",
            "--max-iter", "5"]
    outs = both(args)
    ratio_row("walk N = 96: linearise, 1 thread over 2 (speed-up)", "sbcd " + " ".join(args),
              lambda o: result(o, 96, 1)["linearize_s"] / result(o, 96, 2)["linearize_s"], outs,
              fmt=lambda v: f"{v:.2f}")
    text = (f"This build against `{label}`, both built with the workspace's settings and run "
            f"alternately in the same run, {rounds} rounds; each figure is the median over the "
            "rounds, the ratio the median of the rounds' ratios (this build over the baseline; "
            "its range in brackets). A shared machine's timings swing: the ratios are the "
            "figures to read. Times in ms.\n\n")
    text += table(["figure", "command", "baseline", "this build", "ratio"], rows)
    inv = []
    for path in sorted(glob.glob(os.path.join(ROOT, "data", "tasks", "*.json"))):
        rel = os.path.relpath(path, ROOT)
        out = run([base, "solve", rel, "--json"], check=False)
        b = json.loads(out) if out.strip() else None
        n1 = json.loads(run([SBCD, "solve", rel, "--json"]))
        n2 = json.loads(run([SBCD, "solve", rel, "--json", "--threads", "2"]))
        if b is None:
            cost = "– (the baseline does not read this file)"
        elif n1["cost"] == b["cost"]:
            cost = "0 (same bits)"
        else:
            cost = f"{abs(n1['cost'] - b['cost']) / max(abs(b['cost']), 1e-300):.1e}"
        inv.append([f"`{rel}`", f"{b['iterations'] if b else '–'} / {n1['iterations']}", cost,
                    "yes" if (n1["cost"] == n2["cost"] and n1["iterations"] == n2["iterations"])
                    else "**no**"])
    text += ("\n\nEvery task, both builds, one solve each: `sbcd solve TASK --json` "
             "(and `--threads 2` for this build).\n\n")
    text += table(["task", "iterations: baseline / this build", "cost: relative difference",
                   "this build: same cost and iterations on 2 threads"], inv)
    return text


SECTIONS = {
    "solves": ("Cold solves", section_solves),
    "iteration": ("Where an iteration's time goes", section_iteration),
    "variants": ("Robustness over walk variants", section_variants),
    "ipopt": ("Against IPOPT", section_ipopt),
    "crocoddyl": ("Against Crocoddyl", section_crocoddyl),
    "scaling": ("Horizon and threads", section_scaling),
    "mpc": ("Replanning", section_mpc),
    "rate": ("Replanning at a controller's rate", section_rate),
    "mcap": ("The iteration log's cost", section_mcap),
    "protobuf": ("The iteration log's messages: protobuf and JSON", section_protobuf),
    "live": ("Serving the loop live", section_live),
    "python": ("The Python package", section_python),
    "baseline": ("Against an earlier build", section_baseline),
}


def existing_sections(path):
    """The `## ` sections of an existing page by title, each as written."""
    if not os.path.exists(path):
        return {}
    with open(path) as f:
        chunks = f.read().split("\n## ")[1:]
    return {c.split("\n", 1)[0]: "## " + c.rstrip("\n") + "\n" for c in chunks}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--out", default=os.path.join(ROOT, "docs", "benchmarks.md"))
    parser.add_argument("--section", action="append", choices=sorted(SECTIONS))
    parser.add_argument("--baseline", help="an earlier sbcd binary (section baseline)")
    parser.add_argument("--baseline-label", help="what the baseline is, e.g. its commit")
    parser.add_argument("--baseline-rev",
                        help="the baseline's commit: with --baseline-scheme, also time the "
                             "walk, trot and gallop on the baseline's own problem")
    parser.add_argument("--baseline-scheme", choices=["first-order", "midpoint"],
                        help="the rotation scheme the baseline's files mean")
    parser.add_argument("--baseline-protobuf-bench",
                        help="benches/mcap_protobuf built at the baseline (section protobuf)")
    args = parser.parse_args()
    BASELINE["binary"] = args.baseline and os.path.abspath(args.baseline)
    BASELINE["label"] = args.baseline_label
    BASELINE["rev"] = args.baseline_rev
    BASELINE["scheme"] = args.baseline_scheme
    BASELINE["protobuf_bench"] = (args.baseline_protobuf_bench
                                  and os.path.abspath(args.baseline_protobuf_bench))
    if not os.path.exists(SBCD):
        sys.exit(f"{SBCD} is missing: cargo build --release -p sbcd-cli --features count-allocations")
    m = machine()
    parts = [
        "# Benchmarks\n",
        "Written by `python3 benches/report.py`; do not edit by hand. Each section "
        "says when, on which CPU and at which commit it was measured.\n",
    ]
    stamp = table(["date", "CPU", "commit", "toolchain"],
                  [[m["date"], m["cpu"], m["commit"], m["rustc"]]])
    kept = existing_sections(args.out) if args.section else {}
    for key in SECTIONS:
        title, build = SECTIONS[key]
        if args.section and key not in args.section:
            if title in kept:
                parts.append(kept[title])
            continue
        print(f"measuring {key} …", file=sys.stderr, flush=True)
        body = build(args.quick)
        if body is None:  # nothing to measure with: keep what the page has
            kept = kept or existing_sections(args.out)
            if title in kept:
                parts.append(kept[title])
            continue
        parts.append(f"## {title}\n\n{stamp}\n\n{body}\n")
    with open(args.out, "w") as f:
        f.write("\n".join(parts))
    print(f"wrote {os.path.relpath(args.out, ROOT)}", file=sys.stderr)


if __name__ == "__main__":
    main()
