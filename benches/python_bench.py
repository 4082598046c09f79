"""The Python package's costs: the overhead of a warm replan over the Rust
call, `solve_many` on 1 and 2 threads, and the Ray path's overhead.

    pip install ./crates/python [ray]
    python3 benches/python_bench.py [--json] [--repeats 3]

- replan overhead: a closed loop on `sbcd.Plant` (the walk, 48 warm
  replans after the cold solve); per replan, the wall time of
  `planner.replan(x, dt)` in Python minus the latency the planner measures
  inside Rust (the GIL release, the argument and the report dict), median
  and 90th percentile; `input_now` (a fresh array) is timed separately.
- solve_many: 32 walk variants (10 and 12 steps x 16 step lengths from
  0.12 to 0.27 m), best of `--repeats` wall times on 1 and 2 threads, run in turn.
- the machine's ceiling, beside it: two pure-Python loops run one after the
  other against two pool processes at once, best of `--repeats` in turn; on a
  shared VM a neighbour's load keeps this below 2.
- Ray (if installed): the same 32 plans through examples/python/sweep_ray.py's
  `plan` on a local Ray with 2 CPUs, against solve_many on 2 threads; the
  difference per plan is Ray's overhead (start-up excluded).
"""

import argparse
import json
import multiprocessing
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import sbcd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples" / "python"))
from sweep_ray import plan, walk_variant  # noqa: E402


def replan_overhead(replans=48):
    task = sbcd.Task.load(ROOT / "data" / "tasks" / "walk.json")
    planner, plant = sbcd.Planner(task), sbcd.Plant(task)
    planner.solve_cold()
    x = planner.states[0].copy()
    overheads, input_now, rust = [], [], []
    for _ in range(replans):
        t0 = time.perf_counter()
        u = planner.input_now
        t1 = time.perf_counter()
        x = plant.simulate(x, u)
        t2 = time.perf_counter()
        report = planner.replan(x, u[0])
        t3 = time.perf_counter()
        input_now.append(t1 - t0)
        overheads.append((t3 - t2) - report["latency_s"])
        rust.append(report["latency_s"])
        if report["status"] != "converged":
            raise SystemExit(f"replan: {report}")
    us = lambda v: 1e6 * v  # noqa: E731
    return {"replans": replans,
            "overhead_median_us": us(statistics.median(overheads)),
            "overhead_p90_us": us(float(np.percentile(overheads, 90))),
            "input_now_median_us": us(statistics.median(input_now)),
            "rust_latency_median_ms": 1e3 * statistics.median(rust)}


def variants():
    base = sbcd.Task.load(ROOT / "data" / "tasks" / "walk.json").to_dict(inline_robot=True)
    lengths = [0.12 + 0.01 * i for i in range(16)]
    return [sbcd.Task.from_dict(walk_variant(base, steps, round(length, 2)))
            for steps in (10, 12) for length in lengths]


def best_walls(fs, repeats):
    """Best wall time of each of `fs`, run in turn `repeats` times, so that a
    neighbour's load on a shared machine falls on all of them alike."""
    best, outs = [float("inf")] * len(fs), [None] * len(fs)
    for _ in range(repeats):
        for i, f in enumerate(fs):
            t0 = time.perf_counter()
            outs[i] = f()
            best[i] = min(best[i], time.perf_counter() - t0)
    return best, outs


def batch(tasks, repeats):
    (one, two), (plans, _) = best_walls(
        [lambda: sbcd.solve_many(tasks, threads=1), lambda: sbcd.solve_many(tasks, threads=2)],
        repeats)
    return {"plans": len(tasks), "converged": sum(p.converged for p in plans),
            "iterations_median": statistics.median(p.iterations for p in plans),
            "one_thread_s": one, "two_threads_s": two, "speed_up": one / two}, two


def spin(n=3_000_000):
    total = 0
    for i in range(n):
        total += i
    return total


def ceiling(repeats):
    with multiprocessing.Pool(2) as pool:
        pool.map(spin, [1, 1])  # workers up
        (one, two), _ = best_walls(
            [lambda: (spin(), spin()), lambda: pool.map(spin, [3_000_000] * 2)], repeats)
    return {"one_after_the_other_s": one, "at_once_s": two, "speed_up": one / two}


def ray_overhead(tasks, solve_many_two):
    try:
        import ray
    except ImportError:
        return {"skipped": "ray is not installed"}
    t0 = time.perf_counter()
    # The workers import `plan` from the example, as the driver does.
    examples = {"env_vars": {"PYTHONPATH": str(ROOT / "examples" / "python")}}
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False,
             runtime_env=examples)
    remote_plan = ray.remote(num_cpus=1)(plan)
    ray.get([remote_plan.remote(tasks[0]) for _ in range(2)])  # workers up, imports done
    start_up = time.perf_counter() - t0
    t1 = time.perf_counter()
    results = ray.get([remote_plan.remote(task) for task in tasks])
    wall = time.perf_counter() - t1
    ray.shutdown()
    return {"plans": len(results), "start_up_s": start_up, "wall_s": wall,
            "solve_many_two_threads_s": solve_many_two,
            "overhead_per_plan_ms": 1e3 * (wall - solve_many_two) / len(results)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    tasks = variants()
    result = {"replan": replan_overhead()}
    result["solve_many"], two = batch(tasks, args.repeats)
    result["ceiling"] = ceiling(args.repeats)
    result["ray"] = ray_overhead(tasks, two)
    if args.json:
        print(json.dumps(result))
        return
    r, b, y = result["replan"], result["solve_many"], result["ray"]
    print(f"warm replan: Python overhead median {r['overhead_median_us']:.1f} us "
          f"(p90 {r['overhead_p90_us']:.1f} us) over {r['rust_latency_median_ms']:.2f} ms in Rust; "
          f"input_now {r['input_now_median_us']:.1f} us")
    print(f"solve_many, {b['plans']} walks ({b['converged']} converged): "
          f"1 thread {b['one_thread_s']:.3f} s, 2 threads {b['two_threads_s']:.3f} s, "
          f"x{b['speed_up']:.2f} (two spinning processes: x{result['ceiling']['speed_up']:.2f})")
    if "skipped" in y:
        print(f"ray: skipped ({y['skipped']})")
    else:
        print(f"ray, 2 local CPUs: {y['wall_s']:.3f} s for {y['plans']} plans "
              f"(start-up {y['start_up_s']:.1f} s), {y['overhead_per_plan_ms']:.2f} ms per plan "
              f"over solve_many")


if __name__ == "__main__":
    main()
