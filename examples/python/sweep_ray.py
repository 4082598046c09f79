"""Plans a sweep of walks over Ray: step lengths x step counts of the
shipped walk, one `sbcd.Task` per Ray task, the plans gathered as arrays.

    pip install ./crates/python ray
    python examples/python/sweep_ray.py                    # a local Ray
    python examples/python/sweep_ray.py --address auto     # a running cluster
    python examples/python/sweep_ray.py --lengths 0.15 0.2 --steps 4 8 --out sweep.npz

Each task travels to its worker pickled (its robot inline), is solved there
on one thread, and comes back as NumPy arrays; `--out` saves them with
`numpy.savez` as `<name>/<field>` entries (com, com_velocity, duration,
force, ...) beside a `summary` JSON string. On one machine, `sbcd.solve_many`
does the same without Ray's per-task overhead (docs/design.md, "Batch plans").
"""

import argparse
import json
import sys
import time
from pathlib import Path

# numpy, sbcd and ray are imported where they are used, so that
# `walk_variant` serves scripts without them (benches/walk_variants.py).
ROOT = Path(__file__).resolve().parents[2]
WALK = ROOT / "data" / "tasks" / "walk.json"
FIELDS = ("time", "com", "com_velocity", "angular_momentum", "end_position",
          "duration", "stiffness", "cmp_offset", "force")


def walk_variant(base, steps, length, substeps=None):
    """The walk task dict `base` with `steps` steps of `length` metres: its
    landing spots and cycle stride (multiples of its 0.2 m step) scaled, two
    phases per step."""
    task = json.loads(json.dumps(base))
    task["name"] = f"walk_{steps}x{length:g}" + (f"_{substeps}" if substeps else "")
    if substeps:
        task["model"]["rotation_substeps"] = substeps
    reference = task["reference"]
    reference["phase_count"] = 2 * steps
    scale = length / 0.2
    for phase in reference["phases"]:
        for spot in phase.get("landing") or []:
            if spot is not None:
                spot[0] *= scale
    reference["cycle"]["stride"][0] *= scale
    return task


def sweep(lengths, steps):
    """One `sbcd.Task` per (step count, step length) pair."""
    import sbcd

    base = sbcd.Task.load(WALK).to_dict(inline_robot=True)
    return [sbcd.Task.from_dict(walk_variant(base, n, length)) for n in steps for length in lengths]


def plan(task):
    """Solves `task` (an `sbcd.Task`) and returns its plan as arrays and its figures."""
    solution = task.solve(threads=1)
    arrays = {field: getattr(solution, field) for field in FIELDS}
    summary = {"name": task.name, "status": solution.status,
               "iterations": solution.iterations, "solve_time_s": solution.solve_time_s,
               "cost": solution.cost["total"]}
    return summary, arrays


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--address", help="a Ray cluster's address (default: start a local Ray)")
    parser.add_argument("--lengths", type=float, nargs="+", default=[0.15, 0.2, 0.25])
    parser.add_argument("--steps", type=int, nargs="+", default=[4, 8, 12])
    parser.add_argument("--num-cpus", type=int, help="CPUs of a local Ray (default: all)")
    parser.add_argument("--out", type=Path, help="save the plans here (.npz)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    args = parser.parse_args(argv)

    import numpy as np
    import ray

    ray.init(address=args.address, num_cpus=args.num_cpus, include_dashboard=False,
             log_to_driver=False, configure_logging=False)
    remote_plan = ray.remote(num_cpus=1)(plan)
    tasks = sweep(args.lengths, args.steps)
    start = time.perf_counter()
    results = ray.get([remote_plan.remote(task) for task in tasks])
    wall = time.perf_counter() - start
    ray.shutdown()

    summaries = [s for s, _ in results]
    report = {"plans": len(results), "wall_s": wall,
              "solve_s": sum(s["solve_time_s"] for s in summaries),
              "converged": sum(s["status"] == "converged" for s in summaries),
              "summaries": summaries}
    if args.out:
        entries = {f"{s['name']}/{k}": v for s, arrays in results for k, v in arrays.items()}
        np.savez(args.out, summary=json.dumps(summaries), **entries)
    if args.json:
        print(json.dumps(report))
    else:
        for s in summaries:
            print(f"{s['name']}: {s['status']}, {s['iterations']} iterations, "
                  f"{1e3 * s['solve_time_s']:.1f} ms")
        print(f"{report['plans']} plans, {report['converged']} converged, "
              f"{wall:.2f} s wall ({report['solve_s']:.2f} s solving)")
    return 0 if report["converged"] == report["plans"] else 1


if __name__ == "__main__":
    sys.exit(main())
