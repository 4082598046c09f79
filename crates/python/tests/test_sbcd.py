"""Behaviour of the Python package against the command line it wraps.

Each test states the invariant it guards. The command line is
`target/release/sbcd` of this checkout (or `$SBCD_CLI`); `.ci/run` builds
it before it runs these tests.
"""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import sbcd

ROOT = Path(__file__).resolve().parents[3]
TASKS = ROOT / "data" / "tasks"
CLI = Path(os.environ.get("SBCD_CLI", ROOT / "target" / "release" / "sbcd"))


def cli(*args, check=True):
    """Runs the command line; returns the completed process."""
    if not CLI.exists():
        pytest.fail(f"{CLI} is missing: build it with `cargo build --release --bin sbcd`")
    done = subprocess.run([str(CLI), *map(str, args)], capture_output=True, text=True)
    if check and done.returncode != 0:
        pytest.fail(f"sbcd {' '.join(map(str, args))} exited {done.returncode}: {done.stderr}")
    return done


def cli_solution(task, tmp_path):
    out = tmp_path / f"{task}-solution.json"
    cli("solve", TASKS / f"{task}.json", "--out", out)
    return json.loads(out.read_text())


@pytest.mark.parametrize("task", ["still", "walk"])
def test_solve_matches_the_cli_solution_file_bitwise(task, tmp_path):
    """task -> solve -> arrays equal, bit for bit, to `sbcd solve --out`."""
    file = cli_solution(task, tmp_path)
    plan = sbcd.Task.load(TASKS / f"{task}.json").solve()
    assert plan.status == file["status"] == "converged"
    assert plan.iterations == file["iterations"]
    states, inputs = file["states"], file["inputs"]
    expected = {
        "com": [s["com"] for s in states],
        "base": [s["base"] for s in states],
        "com_velocity": [s["com_velocity"] for s in states],
        "angular_momentum": [s["angular_momentum"] for s in states],
        "time": [s["time"] for s in states],
        "end_position": [[e["position"] for e in s["ends"]] for s in states],
        "duration": [u["duration"] for u in inputs],
        "stiffness": [[e["stiffness"] for e in u["ends"]] for u in inputs],
        "cmp_offset": [[e["cmp_offset"] for e in u["ends"]] for u in inputs],
        "end_velocity": [[e["velocity"] for e in u["ends"]] for u in inputs],
        "force": [[w["force"] for w in ends] for ends in file["wrenches"]],
        "moment": [[w["moment"] for w in ends] for ends in file["wrenches"]],
    }
    for name, values in expected.items():
        got = getattr(plan, name)
        assert got.dtype == np.float64, name
        assert np.array_equal(got, np.array(values)), name
    mine = plan.to_dict()
    for d in (mine, file):
        d.pop("solve_time_s")
    assert mine == file
    # The cost dict is the file's cost object: same parts, same order.
    assert list(plan.cost.items()) == list(file["cost"].items())
    assert plan.states.shape == (len(states), plan.states.shape[1])
    assert plan.inputs.shape[0] == len(inputs)


def test_walk_problem_round_trips_through_a_dict(tmp_path):
    """Problem.to_dict -> from_dict gives the same problem as `sbcd solve --export-problem`."""
    exported = tmp_path / "walk-problem.json"
    cli("solve", TASKS / "walk.json", "--max-iter", "1", "--export-problem", exported, check=False)
    problem = sbcd.Task.load(TASKS / "walk.json").problem()
    assert problem.to_dict() == json.loads(exported.read_text())
    again = sbcd.Problem.from_dict(problem.to_dict())
    assert again.horizon == problem.horizon == 24
    assert np.array_equal(again.solve().states, sbcd.Problem.load(exported).solve().states)


def test_task_from_dict_is_the_task_file():
    """A task file's dict, with its robot resolved against the file's folder, solves as the file does."""
    d = json.loads((TASKS / "still.json").read_text())
    from_dict = sbcd.Task.from_dict(d, base=TASKS).solve()
    assert np.array_equal(from_dict.states, sbcd.Task.load(TASKS / "still.json").solve().states)
    robot = json.loads((TASKS / d["robot"]).read_text())
    inline = sbcd.Task.from_dict({**d, "robot": robot}).solve()
    assert np.array_equal(inline.states, from_dict.states)


def test_linearize_matches_the_cli():
    """linearize(problem, knot, solution) is `sbcd linearize --json` at the guess and at a plan."""
    problem = sbcd.Problem.load(TASKS / "walk.json")
    fx, fu = sbcd.linearize(problem, 3)
    out = json.loads(cli("linearize", TASKS / "walk.json", "--knot", "3", "--json").stdout)
    assert np.array_equal(fx, np.array(out["F_x"]))
    assert np.array_equal(fu, np.array(out["F_u"]))
    ndx = problem.sizes[1]
    assert fx.shape == (ndx, ndx) and fu.shape == (ndx, problem.sizes[2])
    plan = problem.solve()
    fx_plan, _ = sbcd.linearize(problem, 3, plan)
    assert not np.array_equal(fx_plan, fx)


def test_non_convergence_is_a_status():
    """A capped solve returns its iterate with a status; it raises nothing."""
    plan = sbcd.Task.load(TASKS / "walk.json").solve(max_iter=2)
    assert plan.status == "iteration_limit" and not plan.converged
    assert plan.iterations == 2 and np.isfinite(plan.states).all()


def test_replanning_in_a_python_loop():
    """Replans after a partial interval: the plant runs 0.02 s, the planner keeps the phase's clock."""
    task = sbcd.Task.load(TASKS / "walk.json")
    planner = sbcd.Planner(task, {"max_iterations": 200}, tail="periodic")
    plant = sbcd.Plant(task)
    assert planner.solve_cold()["status"] == "converged"
    x = planner.states[0].copy()
    for k in range(5):
        x = plant.simulate(x, planner.input_now, duration=0.02)
        report = planner.replan(x, 0.02)
        assert report["status"] == "converged", (k, report)
        assert report["dropped_intervals"] == 0
        assert abs(report["time_into_interval_s"] - 0.02 * (k + 1)) < 1e-12
    # Two halves are the whole: the held-input ODE is autonomous, up to the
    # ends' held positions, which a stance foot's residual velocity (about
    # 3e-6 m/s here) moves between the halves (measured: 1.3e-6 m/s on the
    # CoM velocity).
    u = planner.input_now
    half = plant.simulate(plant.simulate(x, u, duration=0.25), u, duration=0.25)
    whole = plant.simulate(x, u, duration=0.5)
    assert np.allclose(half, whole, rtol=0, atol=1e-5)
    assert not np.array_equal(half, whole)
    for bad in (0.0, -1.0, float("nan"), 1e6, 1e308):
        with pytest.raises(ValueError, match="duration"):
            plant.simulate(x, u, duration=bad)
    bad_state = x.copy()
    bad_state[7] = float("nan")
    with pytest.raises(ValueError, match=r"state\[7\] = NaN"):
        plant.simulate(bad_state, u)
    with pytest.raises(ValueError, match="planner setting"):
        sbcd.Planner(task, running_input_weight=-1.0)
    with pytest.raises(ValueError, match="elapsed_time"):
        planner.replan(x, 1e308)


def test_a_50_hz_loop_finishes_its_phases():
    """5 s of walking replanned at 50 Hz: every replan converges and the phases end."""
    loop = sbcd.ClosedLoop(sbcd.Task.load(TASKS / "walk.json"), rate_hz=50)
    run = loop.run(seconds=5)
    assert run["stopped"] is None
    assert run["replans"] == 250 and run["converged"] == 250
    assert run["phases_finished"] >= 4, run["phases_finished"]
    assert run["distance_x"] > 0.2
    low, high = run["com_height_range"]
    assert 0.7 < low and high < 0.74
    with pytest.raises(ValueError, match="rate"):
        sbcd.ClosedLoop(sbcd.Task.load(TASKS / "walk.json"), rate_hz=0)


def test_a_loop_with_the_rows_inside_the_intervals_walks():
    """interior_rows=True: a 50 Hz loop of 2 s walks on, its cold solve converged; a bad value is an error naming it."""
    task = sbcd.Task.load(TASKS / "walk.json")
    loop = sbcd.ClosedLoop(task, rate_hz=50, interior_rows=True)
    run = loop.run(seconds=2)
    assert run["stopped"] is None
    assert loop.cold_solve["status"] == "converged"
    assert run["phases_finished"] >= 1, run["phases_finished"]
    low, high = run["com_height_range"]
    assert 0.7 < low and high < 0.74
    with pytest.raises(TypeError):
        sbcd.Planner(task, interior_rows="on")


def test_solve_with_the_rows_inside_the_intervals_matches_the_cli(tmp_path):
    """interior_rows=True is `sbcd solve --interior-rows on`: the same iterations and cost."""
    out = tmp_path / "walk-rows.json"
    cli("solve", TASKS / "walk.json", "--interior-rows", "on", "--out", out)
    file = json.loads(out.read_text())
    plan = sbcd.Task.load(TASKS / "walk.json").solve(interior_rows=True)
    assert plan.status == file["status"] == "converged"
    assert plan.iterations == file["iterations"]
    assert plan.cost["total"] == file["cost"]["total"]
    off = sbcd.Task.load(TASKS / "walk.json").solve(interior_rows=False)
    assert off.cost["total"] < plan.cost["total"]


def test_solve_many_is_bitwise_the_sequential_solves():
    """solve_many on 2 threads returns, in order, exactly the solutions of one-by-one solves."""
    tasks = [sbcd.Task.load(TASKS / f"{name}.json") for name in ("walk", "still", "long-jump", "walk")]
    many = sbcd.solve_many(tasks, threads=2)
    assert len(many) == len(tasks)
    for task, plan in zip(tasks, many):
        alone = task.solve()
        assert plan.status == alone.status and plan.iterations == alone.iterations
        assert np.array_equal(plan.states, alone.states)
        assert np.array_equal(plan.inputs, alone.inputs)


def test_solve_writes_the_log_and_the_animation(tmp_path):
    """mcap= and animation= write files `sbcd recover` reads as complete; existing files need force=True."""
    log, animation = tmp_path / "still.mcap", tmp_path / "still-animation.mcap"
    task = sbcd.Task.load(TASKS / "still.json")
    task.solve(mcap=log, animation=animation)
    assert log.stat().st_size > 0 and animation.stat().st_size > 0
    with pytest.raises(ValueError, match="exists"):
        task.solve(mcap=log)
    task.solve(mcap=log, force=True)


# Broken inputs: (file name, text); each must fail in Python with the
# message the command line prints (exit status 2).
def _broken_files(tmp_path):
    walk = json.loads((TASKS / "walk.json").read_text())
    walk["robot"] = str(TASKS / walk["robot"])
    friction = json.loads(json.dumps(walk))
    friction["limits"]["friction"] = -0.5
    unknown = json.loads(json.dumps(walk))
    unknown["weigths"] = unknown.pop("weights")
    no_robot = json.loads(json.dumps(walk))
    no_robot["robot"] = str(tmp_path / "no-such-robot.json")
    endless = json.loads(json.dumps(walk))
    endless["reference"]["phases"][1]["duration"] = 1e308
    return {
        "duration.json": json.dumps(endless),
        "friction.json": json.dumps(friction),
        "misspelt.json": json.dumps(unknown),
        "no-robot.json": json.dumps(no_robot),
        "not-json.json": "{ this is not json",
        "robot.json": (ROOT / "data" / "robots" / "seed-biped.json").read_text(),
        "empty.json": "",
    }


def test_bad_input_raises_the_cli_message(tmp_path):
    """Every file `sbcd solve` rejects with exit 2 raises ValueError with the same message."""
    files = _broken_files(tmp_path)
    files["missing.json"] = None
    for name, text in files.items():
        path = tmp_path / name
        if text is not None:
            path.write_text(text)
        done = cli("solve", path, check=False)
        assert done.returncode == 2, (name, done.stderr)
        message = done.stderr.strip().removeprefix("error: ")
        with pytest.raises(ValueError) as raised:
            sbcd.Problem.load(path)
        assert str(raised.value) == message, name
        named = tmp_path / ("no-such-robot.json" if name == "no-robot.json" else name)
        assert str(named) in message, name


def test_bad_arguments_raise_value_errors():
    """Wrong kinds, sizes and settings raise ValueError naming what is wrong."""
    task = sbcd.Task.load(TASKS / "still.json")
    with pytest.raises(ValueError, match="expected a task file"):
        sbcd.Task.load(ROOT / "data" / "robots" / "seed-biped.json")
    with pytest.raises(ValueError, match='unknown planner setting "max_iter"'):
        sbcd.Planner(task, max_iter=3)
    with pytest.raises(ValueError, match="max_iterations"):
        sbcd.Planner(task, max_iterations=0)
    with pytest.raises(ValueError, match="barrier.weight = 0.0001"):
        sbcd.Planner(task, barrier="warm", barrier_weight=1e-4)
    with pytest.raises(ValueError, match="disturbance_threshold = NaN"):
        sbcd.Planner(task, disturbance_threshold=float("nan"))
    planner = sbcd.Planner(task)
    planner.solve_cold()
    with pytest.raises(ValueError, match="measured_state has 3 entries"):
        planner.replan(np.zeros(3), 0.1)
    with pytest.raises(ValueError, match="knot 99"):
        sbcd.linearize(task.problem(), 99)
    with pytest.raises(ValueError, match="threads = 0"):
        sbcd.solve_many([task], threads=0)
    with pytest.raises(ValueError, match="limits.friction"):
        d = task.to_dict()
        d["limits"]["friction"] = float("nan")
        sbcd.Task.from_dict(d, base=TASKS)


def test_ray_sweep_example(tmp_path):
    """examples/python/sweep_ray.py on a local Ray returns, as arrays, exactly the plans solved here."""
    try:
        import ray  # noqa: F401
    except ImportError as e:
        pytest.skip(f"Ray cannot be imported ({e}); `pip install ray` to run this test")
    import sys

    out = tmp_path / "sweep.npz"
    example = ROOT / "examples" / "python" / "sweep_ray.py"
    done = subprocess.run(
        [sys.executable, str(example), "--lengths", "0.15", "0.25", "--steps", "3", "--num-cpus", "2",
         "--json", "--out", str(out)],
        capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["plans"] == report["converged"] == 2
    sys.path.insert(0, str(example.parent))
    from sweep_ray import sweep

    saved = np.load(out)
    for task in sweep([0.15, 0.25], [3]):
        plan = task.solve()
        assert np.array_equal(saved[f"{task.name}/com"], plan.com), task.name
        assert np.array_equal(saved[f"{task.name}/force"], plan.force), task.name


def test_the_package_readme_example_runs(tmp_path, monkeypatch):
    """crates/python/README.md's example runs as written (from the repository's root)."""
    import re

    text = (ROOT / "crates" / "python" / "README.md").read_text()
    code = re.findall(r"```python\n(.*?)```", text, re.S)[0]
    monkeypatch.chdir(ROOT)
    code = code.replace('mcap="walk.mcap"', f'mcap={str(tmp_path / "walk.mcap")!r}')
    scope = {}
    exec(compile(code, "README.md", "exec"), scope)
    assert scope["plan"].converged and scope["report"]["status"] == "converged"
    assert all(p.converged for p in scope["plans"])


def test_a_solve_never_writes_the_files_it_was_read_from(tmp_path):
    """mcap=/animation= naming the task, its robot or a problem file it was read from raise ValueError, even with force=True; the file is unchanged."""
    task_file = tmp_path / "still.json"
    d = json.loads((TASKS / "still.json").read_text())
    robot_file = tmp_path / "robot.json"
    robot_file.write_text((ROOT / "data" / "robots" / "seed-biped.json").read_text())
    d["robot"] = "robot.json"
    task_file.write_text(json.dumps(d))
    before = task_file.read_bytes(), robot_file.read_bytes()
    task = sbcd.Task.load(task_file)
    with pytest.raises(ValueError, match="is the input"):
        task.solve(mcap=task_file, force=True)
    with pytest.raises(ValueError, match="is the input"):
        task.solve(animation=robot_file, force=True)
    with pytest.raises(ValueError, match="is the input"):
        sbcd.Problem.load(task_file).solve(mcap=task_file, force=True)
    with pytest.raises(ValueError, match="is also the mcap output"):
        task.solve(mcap=tmp_path / "a.mcap", animation=tmp_path / "a.mcap")
    assert (task_file.read_bytes(), robot_file.read_bytes()) == before
    assert not (tmp_path / "a.mcap").exists()


def test_hostile_inputs_raise_value_errors_naming_the_file(tmp_path):
    """A FIFO, a device, a dict without a robot, duplicate end names and 1e308 masses raise ValueError (never KeyError, never a hang) naming the file and the field."""
    fifo = tmp_path / "task.fifo"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="FIFO"):
        sbcd.Task.load(fifo)
    with pytest.raises(ValueError, match="regular file"):
        sbcd.Problem.load("/dev/zero")
    with pytest.raises(ValueError, match="<task dict>.*robot"):
        sbcd.Task.from_dict({})
    d = json.loads((TASKS / "still.json").read_text())
    robot = json.loads((ROOT / "data" / "robots" / "seed-biped.json").read_text())
    robot["ends"][1]["name"] = robot["ends"][0]["name"]
    with pytest.raises(ValueError, match=r"<robot dict>: ends\[1\]\.name"):
        sbcd.Task.from_dict({**d, "robot": robot})
    heavy = json.loads((ROOT / "data" / "robots" / "seed-biped.json").read_text())
    heavy["mass"] = 1e308
    path = tmp_path / "heavy.json"
    path.write_text(json.dumps(heavy))
    with pytest.raises(ValueError, match=r"heavy\.json: mass = 1e308"):
        sbcd.Task.from_dict({**d, "robot": str(path)})
