"""Solves an instantiated SBCD problem (docs/problem.md, section 8: `sbcd-problem/2`, or
`sbcd-problem/1`) with CasADi + IPOPT, the seed's own method, as a reference
for our iLQR/DDP solver.

    pip install casadi            # tested with casadi 3.8.2
    cargo build --release -p sbcd-cli
    ./target/release/sbcd solve data/tasks/walk.json \
        --export-problem /tmp/walk-problem.json --out /tmp/walk-solution.json --force
    python3 benches/ipopt_reference.py /tmp/walk-problem.json \
        [--solution /tmp/walk-solution.json] [--rows hard|barrier] \
        [--init reference|solution|ITERATE.json] [--hessian exact|limited-memory] \
        [--interior-rows file|on|off] [--box-sample-states transition|substeps] \
        [--rows-at ROWS.json] \
        [--json] [--log FILE] [--max-iter N] [--ipopt-option KEY=VALUE ...]

With the rows inside the intervals (docs/problem.md, section 5), from our
two-phase plan:

    cargo run --release --example inside_intervals -- --interior-rows \
        --threshold-scale 100 --out /tmp/inside data/tasks/walk.json
    python3 benches/ipopt_reference.py /tmp/inside/walk-problem.json \
        --solution /tmp/inside/walk-solution.json \
        --rows-at /tmp/inside/walk-rows.json --init solution

The nonlinear program is the problem of the file (docs/problem.md,
sections 2–5, version 2, with crates/model, crates/ocp and crates/solver as
the ground truth):

- decision variables: the states x_1 ... x_N (x_0 is the problem's fixed
  initial state) and the inputs u_0 ... u_{N-1}, in the flat point layout of
  crates/model/src/layout.rs (quaternions kept as their 4 entries);
- equality constraints (multiple shooting): x_{k+1} = f(x_k, u_k), the
  closed-form transition of crates/model/src/transition.rs, including the
  n_div base-rotation sub-steps; the quaternion updates are products of unit
  quaternions, so every feasible point has unit quaternions;
- objective J = task + complementarity (crates/ocp/src/cost.rs): task
  tracking ½ Σ_i w_x,i e_i² + ½ Σ_j w_u,j (u_k − u_ref)_j² with the file's
  weights as the diagonal of the quadratic form (orientation errors
  e = Log(q ⊗ q_ref⁻¹)), and complementarity w_c² Σ (...) with no ½;
- the active constraint rows g_i(x_k, u_k) ≥ 0 of docs/problem.md
  section 5 (crates/ocp/src/constraint.rs), the surfaces' extents
  included: the placeholder rows of an end in the air (g = 1) and the
  extent rows past a surface's edges are left out, as in
  `constraint_row_active` (crates/ocp/src/solution.rs). Each row is named
  as our RowLayout::blocks names it (`ends[0].friction[0]`,
  `ends[1].hull[3].moment[2]`, `ends[0].box_at[15][5]`, …);
- the rows inside the intervals, when the file's `interior_rows` is true
  (or --interior-rows on), written here from docs/problem.md section 5,
  not from our code: per end in contact, the friction and moment rows at
  the 2K hull points (K = HULL_PIECES = 2: per piece [s_a, s_b] the
  meeting point of the end tangents T = p(s_a) + (tanh(λ̄h)/λ̄) v(s_a),
  h = (s_b − s_a)/2, then p(s_b)), the force and moment and ς divided by
  m g; per end, the box rows at M = BOX_SAMPLES = 16 sample states
  (--box-sample-states: `transition`, main's definition, the transition
  itself over s_j = (j + 1) τ/M; or `substeps`, the interval's own
  rotation sub-step boundaries, M = n_div), the end at p_l + s v_l; and
  per end in contact the extent rows at p_l + τ v_l. --rows chooses how
  the rows enter:
  - hard (the default for `"mode": "interior-point"` files): as NLP
    inequalities g_i ≥ 0, with no barrier in the objective. This is the
    version-2 interior-point problem, min J subject to the dynamics and the
    rows, which our solver approaches by a log-barrier continuation down to
    final_weight. The rows of knot 0 that depend on x_0 alone (the
    kinematic box) are constants: they are left out of the NLP and counted
    only in the smallest row.
  - barrier (the default for fixed-mode files, so for every
    `sbcd-problem/1` file): no inequalities; the objective is
    J + w_b Σ B_δ(g_i) with the relaxed log barrier of
    crates/solver/src/barrier.rs, B_δ(g) = −log g for g ≥ δ and
    ½((g − 2δ)/δ)² − ½ − log δ below. w_b and δ are the file's weight and
    threshold for a fixed barrier; for an interior-point file they are our
    last stage's, final_weight and threshold · final_weight / weight (the
    barrier that `cost.limit` of our solution file reports).

An `sbcd-problem/1` file is read as the problem it defined: its weights
multiplied the error (½‖W e‖²), so they are squared, and its barrier is
fixed with its weight and threshold. A `barrier.saturation` field (version
1's bounded barrier) is rejected, as by our reader.

Every function that our code switches to a series near a singular point
(S/λ̄, (C − 1)/λ̄², Exp, Log) is written here as a smooth `if_else` of a
series and a guarded closed form, so that exact Hessians exist at flight
(λ̄ → ε) and at zero rotations.

The NLP is a CasADi MX graph calling SX functions: the transition and
the box samples' rows (a whole transition per sample) are one function
each, shared by all intervals, and each interval's cost and other rows a
function of its own.

With --solution (an `sbcd-solution/2` or `/1` file of ours), the script
first checks the model against it (with --rows-at, also every row against
the Rust rows at that plan: the `NAME-rows.json` that
`examples/inside_intervals.rs --out` writes; they should agree to ~1e-12): the gaps of the CasADi transition at
our knots (should be ~1e-12), J at our solution against our cost.total
(should agree to ~1e-9 relative; in the fixed mode cost.total includes the
barrier) and the last stage's barrier against cost.limit.

The start (--init):
- reference (the default): our solver's default initial guess
  (`reference_guess` in crates/ocp/src/problem.rs: the reference
  states with x_0 replaced by the initial state, and the reference
  inputs), with IPOPT's own initialisation (multipliers by least squares,
  μ = 0.1).
- solution (the --solution file) or the path of any solution-format file
  (e.g. an unconverged iterate written by `sbcd solve --max-iter K --out
  FILE`): IPOPT is warm-started (warm_start_init_point yes) with multiplier
  estimates. The row multipliers (hard rows) are the primal estimates
  z_i = w (−B_δ′(g_i)) of our last stage's barrier (w = final_weight for an
  interior-point file, so z_i ≈ w/g_i); the dynamics multipliers are the
  least-squares λ = argmin ‖∇Φ + J_dynᵀ λ‖ of Φ = objective − Σ z_i g_i
  (a sparse QR factorisation of the augmented system), and the largest
  |∇Φ + J_dynᵀ λ| that remains is reported as the stationarity of the
  start. With hard rows IPOPT starts at μ = w (mu_init) and the warm-start
  pushes of variables, slacks and multipliers are 1e-10, so that rows of
  ~1e-7 and their multipliers stay where they are.
Every other IPOPT option is its default except tol = 1e-8, max_iter (3000),
the Hessian (exact by default) and any --ipopt-option.

The human-readable report goes to stderr, and so does IPOPT's own log (the
script points its stdout, where IPOPT prints, at stderr; --log FILE writes
the log to FILE instead). With --json, one JSON object goes to stdout:
sizes and options; `check` (with --solution: max_gap, J and rel_difference
at our solution, barrier and limit); `ipopt` (status, success, iterations,
t_wall_s and t_proc_s: CasADi's wall and CPU time of the solve, IPOPT and
the callbacks); J, task, complementarity, barrier (barrier rows; null with
hard rows), objective (J + barrier: what IPOPT minimised), max_gap (the
largest ‖f(x_k, u_k) ⊖ x_{k+1}‖_∞ in tangent coordinates), min_row and
min_row_at (the smallest active row, constants included); `inside` (with
the rows inside the intervals: the smallest hull friction, hull moment,
box-sample and end-extent row, where, and max_violation; the friction
row's violation also in N); `rows_check` (with --rows-at: compared,
max_rel_difference, at, only_rust, only_here); `start`
(the stationarity of a warm start); and with --solution `ours`: J
(task + complementarity of our solution file, its cost.total for an
interior-point file), total (cost.total), rel_J_difference
(J − J_ours)/max(1, |J_ours|), rel_objective_difference (the same for the
objective against J_ours, plus cost.limit with barrier rows),
max_state_difference (tangent ∞-norm over the knots), max_input_difference and
max_force_difference (the ends' forces at the intervals' starts, N).
Non-finite numbers are written as null.
"""

import argparse
import json
import math
import os
import sys
import time

import casadi as ca
import numpy as np

PROBLEM_V2, PROBLEM_V1 = "sbcd-problem/2", "sbcd-problem/1"
SOLUTION_FORMATS = ("sbcd-solution/2", "sbcd-solution/1")
BARRIER_FIELDS = {"mode", "weight", "final_weight", "threshold"}
DEFAULT_FINAL_WEIGHT = 1e-8  # BarrierSettings::default().final_weight
# The rows inside the intervals (docs/problem.md, section 5, "Rows inside the
# intervals"): K pieces, two hull points each, for the wrench rows; M box
# samples (the interval's end included).
HULL_PIECES = 2
BOX_SAMPLES = 16
# Where the box samples' states come from: "transition" (main's definition,
# docs/problem.md section 5: x(s_j) is the transition itself over
# s_j = (j + 1) τ / M, its own n_div sub-steps of s_j / n_div) or "substeps"
# (the interval's own rotation sub-step boundaries s_i = i τ / n_div,
# i = 1 … n_div, with the sub-steps' orientations; M = n_div).
BOX_SAMPLE_STATES = ("transition", "substeps")


def say(*args):
    """Human-readable output: stderr."""
    print(*args, file=sys.stderr)


# --------------------------------------------------------------------------
# Flat layouts (crates/model/src/layout.rs)
# --------------------------------------------------------------------------
# point:   p(3) q(4) v(3) L(3) t(1), per end: p_l(3) q_l(4)
# tangent: p(3) θ(3) v(3) L(3) t(1), per end: p_l(3) θ_l(3)
# input:   τ(1), per end: v_l(3) ω_l(3) λ_l(1) r_l(3) η̂_l(3)
P_COM, P_BASE, P_VEL, P_MOM, P_TIME, P_ENDS, P_PER_END = 0, 3, 7, 10, 13, 14, 7
T_COM, T_BASE, T_VEL, T_MOM, T_TIME, T_ENDS, T_PER_END = 0, 3, 6, 9, 12, 13, 6
U_TAU, U_ENDS, U_PER_END = 0, 1, 13
U_VEL, U_OMEGA, U_LAMBDA, U_CMP, U_MOMENT = 0, 3, 6, 7, 10


def nx_of(n_ends):
    return P_ENDS + P_PER_END * n_ends


def ndx_of(n_ends):
    return T_ENDS + T_PER_END * n_ends


def nu_of(n_ends):
    return U_ENDS + U_PER_END * n_ends


def p_end(l):
    return P_ENDS + P_PER_END * l


def t_end(l):
    return T_ENDS + T_PER_END * l


def u_end(l):
    return U_ENDS + U_PER_END * l


def flat_state(s):
    x = list(s["com"]) + list(s["base"]) + list(s["com_velocity"])
    x += list(s["angular_momentum"]) + [s["time"]]
    for e in s["ends"]:
        x += list(e["position"]) + list(e["orientation"])
    return np.array(x, dtype=float)


def flat_state_weights(s):
    # Same shape as a state, with 3-vectors for the orientations (tangent).
    return flat_state(s)


def flat_input(u):
    out = [u["duration"]]
    for e in u["ends"]:
        out += list(e["velocity"]) + list(e["angular_velocity"]) + [e["stiffness"]]
        out += list(e["cmp_offset"]) + list(e["moment"])
    return np.array(out, dtype=float)


# --------------------------------------------------------------------------
# SO(3) on quaternions, smooth everywhere it is used (crates/model/src/so3.rs)
# --------------------------------------------------------------------------
def cross(a, b):
    return ca.vertcat(
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def qmul(a, b):
    """Hamilton product, scalar first."""
    wa, va = a[0], a[1:4]
    wb, vb = b[0], b[1:4]
    return ca.vertcat(wa * wb - dot(va, vb), wa * vb + wb * va + cross(va, vb))


def qconj(q):
    return ca.vertcat(q[0], -q[1], -q[2], -q[3])


def rotation_matrix(q):
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


# Below this squared argument the smooth functions use their series; the
# closed forms are evaluated at a guarded argument so that no branch ever
# produces NaN (if_else multiplies the unused branch by zero).
SMALL_SQ = 1e-4


def quat_exp(theta):
    """Exp(θ) = [cos(φ/2), sin(φ/2)/φ θ], smooth at θ = 0."""
    a2 = dot(theta, theta)
    big = ca.fmax(a2, SMALL_SQ)
    phi = ca.sqrt(big)
    cos_half = ca.if_else(
        a2 < SMALL_SQ,
        1 - a2 / 8 + a2**2 / 384 - a2**3 / 46080 + a2**4 / 10321920,
        ca.cos(phi / 2),
    )
    k = ca.if_else(
        a2 < SMALL_SQ,
        0.5 - a2 / 48 + a2**2 / 3840 - a2**3 / 645120 + a2**4 / 185794560,
        ca.sin(phi / 2) / phi,
    )
    return ca.vertcat(cos_half, k * theta)


def quat_log(q):
    """Log(q) = 2 atan(s/|w|)/s · sign(w) v with s = |v|, smooth at v = 0.

    Written as v · 2 (atan(z)/z) / w with z² = s²/w², which is even in q
    like our so3::log (it flips q to w ≥ 0 first); singular only at w = 0.
    """
    w, v = q[0], q[1:4]
    z2 = dot(v, v) / (w * w)  # tan²(φ/2)
    big = ca.fmax(z2, SMALL_SQ)
    zb = ca.sqrt(big)
    # atan(z)/z
    ratio = ca.if_else(
        z2 < SMALL_SQ,
        1 - z2 / 3 + z2**2 / 5 - z2**3 / 7 + z2**4 / 9 - z2**5 / 11,
        ca.atan(zb) / zb,
    )
    return v * (2 * ratio / w)


# --------------------------------------------------------------------------
# The closed-form transition (crates/model/src/transition.rs, wrench.rs)
# --------------------------------------------------------------------------
SERIES_Z = 0.25  # our Hyperbolic switches to the series below λ̄²Δ² = 0.25
INV_FACT = [1.0 / math.factorial(n) for n in range(22)]


def hyperbolic(lambda_sq, delta):
    """(C, C − 1, s1 = S/λ̄, c2 = (C − 1)/λ̄²) at time delta, smooth in λ̄²."""
    d2 = delta * delta
    z = lambda_sq * d2
    s = 0
    c2s = 0
    zk = 1
    for k in range(9):
        s = s + zk * INV_FACT[2 * k + 1]
        c2s = c2s + zk * INV_FACT[2 * k + 2]
        zk = zk * z
    series = (z * c2s, delta * s, d2 * c2s)
    # Closed form at a guarded λ̄² (only used where z ≥ SERIES_Z, so λ̄ > 0).
    ls_big = ca.fmax(lambda_sq, 1e-12)
    lam = ca.sqrt(ls_big)
    cosh = ca.cosh(lam * delta)
    closed = (cosh - 1, ca.sinh(lam * delta) / lam, (cosh - 1) / ls_big)
    small = z < SERIES_Z
    cm1, s1, c2 = (ca.if_else(small, a, b) for a, b in zip(series, closed))
    return 1 + cm1, cm1, s1, c2




def read_barrier(b, version):
    """(mode, weight, final_weight, threshold) as files.rs reads them."""
    if "saturation" in b:
        sys.exit("barrier.saturation: the bounded barrier of format version 1 is no longer "
                 "supported: remove the field")
    unknown = set(b) - BARRIER_FIELDS
    if unknown:
        sys.exit(f"barrier: unknown field(s) {sorted(unknown)}")
    weight, threshold = float(b["weight"]), float(b["threshold"])
    if version == PROBLEM_V1:
        for field in ("mode", "final_weight"):
            if field in b:
                sys.exit(f"barrier.{field} is a field of format version 2 "
                         "(version 1 has a fixed barrier)")
        return "fixed", weight, weight, threshold
    mode = b.get("mode", "interior-point")
    if mode not in ("interior-point", "fixed"):
        sys.exit(f'barrier.mode = {mode!r}: expected "interior-point" or "fixed"')
    default_final = weight if mode == "fixed" else DEFAULT_FINAL_WEIGHT
    return mode, weight, float(b.get("final_weight", default_final)), threshold


class Model:
    """The problem's numbers and the CasADi functions built from them."""

    def __init__(self, problem):
        self.version = problem.get("format")
        if self.version not in (PROBLEM_V2, PROBLEM_V1):
            sys.exit(f"not an {PROBLEM_V2} (or {PROBLEM_V1}) file "
                     f"(format = {self.version!r})")
        self.problem = problem
        robot = problem["robot"]
        self.mass = float(robot["mass"])
        self.inertia = np.array(robot["inertia"], dtype=float)
        self.inertia_inv = np.linalg.inv(self.inertia)
        self.lhat = np.array(robot.get("momentum_offset", [0.0, 0.0, 0.0]), dtype=float)
        self.gravity = float(robot.get("gravity", 9.81))
        self.epsilon = float(problem["model"]["epsilon"])
        self.n_div = int(problem["model"]["rotation_substeps"])
        # Version 1 is first order; version 2 defaults to the midpoint rule.
        default_scheme = "first-order" if self.version == PROBLEM_V1 else "midpoint"
        self.rotation_scheme = problem["model"].get("rotation_scheme", default_scheme)
        if self.rotation_scheme not in ("first-order", "midpoint"):
            sys.exit(f"model.rotation_scheme = {self.rotation_scheme!r}: "
                     'expected "first-order" or "midpoint"')
        self.ends = problem["ends"]
        self.n_ends = len(self.ends)
        self.nx, self.ndx, self.nu = nx_of(self.n_ends), ndx_of(self.n_ends), nu_of(self.n_ends)
        self.surfaces = [
            (np.array(s["origin"], float), np.array(s["normal"], float))
            for s in problem["surfaces"]
        ]
        self.frames = [self.surface_frame(n) for _, n in self.surfaces]
        # Extents: per surface (vertices [n][2] counter-clockwise in the surface
        # frame, margin), None when unbounded; E = the most edges of any.
        self.extents = [
            (np.array(sf["extent"], float), float(sf.get("margin", 0.0))) if sf.get("extent")
            else None
            for sf in problem["surfaces"]
        ]
        self.max_edges = max([len(e[0]) for e in self.extents if e is not None], default=0)
        self.interior_rows = self.read_interior_rows(problem)
        self.box_sample_states = "transition"
        self.hull_pieces, self.box_samples = HULL_PIECES, BOX_SAMPLES
        lim = problem["limits"]
        self.duration = lim["duration"]
        self.stiffness_max = lim["stiffness_max"]
        self.mu = lim["friction"]
        self.mu_z = lim["torsion"]
        self.smoothing = lim["friction_smoothing"]
        (self.barrier_mode, self.barrier_weight, self.barrier_final_weight,
         self.barrier_threshold) = read_barrier(problem["barrier"], self.version)
        # The last stage's barrier (BarrierSettings::last): the fixed one, or
        # final_weight with the threshold scaled in proportion.
        if self.barrier_mode == "fixed":
            self.last_weight, self.last_threshold = self.barrier_weight, self.barrier_threshold
        else:
            self.last_weight = self.barrier_final_weight
            self.last_threshold = self.barrier_threshold * (
                self.barrier_final_weight / self.barrier_weight)
        self.wc = problem["complementarity_weight"]
        self.contacts = problem["contacts"]
        self.N = len(self.contacts)
        self.x0 = flat_state(problem["initial_state"])
        self.x_ref = [flat_state(s) for s in problem["reference"]["states"]]
        self.u_ref = [flat_input(u) for u in problem["reference"]["inputs"]]
        w = problem["weights"]
        # The diagonal of the quadratic forms; version 1's multiplied the error.
        square = 2 if self.version == PROBLEM_V1 else 1
        self.w_state = flat_state_weights(w["state"]) ** square
        self.w_input = flat_input(w["input"]) ** square
        self.w_terminal = flat_state_weights(w["terminal_state"]) ** square
        assert len(self.x_ref) == self.N + 1 and len(self.u_ref) == self.N
        assert len(self.w_state) == self.ndx and len(self.w_input) == self.nu

        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        self.f = ca.Function("f", [x, u], [self.transition(x, u)])

    def read_interior_rows(self, problem):
        """The file's `interior_rows` (docs/problem.md, section 8): optional,
        default off; a boolean of version 2 only."""
        if "interior_rows" not in problem:
            return False
        on = problem["interior_rows"]
        if self.version == PROBLEM_V1:
            sys.exit(f"interior_rows = {json.dumps(on)}: is a field of format version 2 "
                     "(version 1 has no rows inside the intervals)")
        if not isinstance(on, bool):
            sys.exit(f"interior_rows = {json.dumps(on)}: expected a boolean (true or false)")
        return on

    def box_sample_count(self):
        """M: the box samples per interval."""
        return self.n_div if self.box_sample_states == "substeps" else self.box_samples

    @staticmethod
    def surface_frame(normal):
        """Columns: tangent x (world x projected), tangent y, normal (contact.rs)."""
        z = normal
        ref = np.array([1.0, 0, 0])
        if np.linalg.norm(ref - z * z[0]) <= 1e-6:
            ref = np.array([0, 1.0, 0])
        xa = ref - z * z.dot(ref)
        xa /= np.linalg.norm(xa)
        return np.column_stack([xa, np.cross(z, xa), z])

    # -- dynamics ----------------------------------------------------------
    def transition(self, x, u, substeps=None):
        """x_{k+1} = f(x_k, u_k); with a list `substeps`, the orientations
        q'_1 … q'_{n_div} of the rotation sub-steps are appended to it."""
        m, n = self.mass, self.n_div
        p, q = x[P_COM:P_COM + 3], x[P_BASE:P_BASE + 4]
        v, L = x[P_VEL:P_VEL + 3], x[P_MOM:P_MOM + 3]
        tau = u[U_TAU]
        g = ca.DM([0, 0, self.gravity])
        eps2 = self.epsilon**2
        # Aggregates (wrench.rs): a₀ from the differences p − p_l − r_l.
        ls = eps2
        P = g
        weighted_cmp = ca.DM.zeros(3)
        local = ca.DM.zeros(3)
        a0 = p * eps2 - g
        for l in range(self.n_ends):
            pl = x[p_end(l):p_end(l) + 3]
            iu = u_end(l)
            lam = u[iu + U_LAMBDA]
            rl = u[iu + U_CMP:iu + U_CMP + 3]
            eta = u[iu + U_MOMENT:iu + U_MOMENT + 3]
            lsq = lam * lam
            ls = ls + lsq
            P = P + pl * lsq
            weighted_cmp = weighted_cmp + rl * lsq
            local = local + (eta - cross(pl, rl)) * lsq
            a0 = a0 + (p - pl - rl) * lsq
        rbar = weighted_cmp / ls
        etabar = cross(P, rbar) + local

        # Base rotation, n_div sub-steps, R re-evaluated at each stage
        # (docs/problem.md, section 4).
        def rate(q_eval, delta):
            _, cm1, s1, _ = hyperbolic(ls, delta)
            dv = v * cm1 + a0 * s1
            Li = L + (cross(dv, rbar) + etabar * delta) * m
            R = rotation_matrix(q_eval)
            r_iinv = ca.mtimes(R, ca.DM(self.inertia_inv))
            return ca.mtimes(ca.mtimes(r_iinv, R.T), Li) - ca.mtimes(r_iinv, ca.DM(self.lhat))

        tau_sub = tau / n
        qi = q
        for i in range(n):
            omega = rate(qi, tau * (i / n))
            if self.rotation_scheme == "midpoint":
                q_mid = qmul(quat_exp(omega * (0.5 * tau_sub)), qi)
                omega = rate(q_mid, tau * ((i + 0.5) / n))
            qi = qmul(quat_exp(omega * tau_sub), qi)
            if substeps is not None:
                substeps.append(qi)

        _, cm1, s1, c2 = hyperbolic(ls, tau)
        dv = v * cm1 + a0 * s1
        parts = [
            p + v * s1 + a0 * c2,
            qi,
            v + dv,
            L + (cross(dv, rbar) + etabar * tau) * m,
            x[P_TIME] + tau,
        ]
        for l in range(self.n_ends):
            o, iu = p_end(l), u_end(l)
            pl, ql = x[o:o + 3], x[o + 3:o + 7]
            vl = u[iu + U_VEL:iu + U_VEL + 3]
            wl = u[iu + U_OMEGA:iu + U_OMEGA + 3]
            parts += [pl + vl * tau, qmul(quat_exp(wl * tau), ql)]
        return ca.vertcat(*parts)

    # -- cost --------------------------------------------------------------
    def orientation_offsets(self):
        """(point offset, tangent offset) of every quaternion."""
        out = [(P_BASE, T_BASE)]
        out += [(p_end(l) + 3, t_end(l) + 3) for l in range(self.n_ends)]
        return out

    def linear_offsets(self):
        out = [(P_COM, T_COM, 3), (P_VEL, T_VEL, 3), (P_MOM, T_MOM, 3), (P_TIME, T_TIME, 1)]
        out += [(p_end(l), t_end(l), 3) for l in range(self.n_ends)]
        return out


    def state_tracking(self, x, x_ref, w):
        """½ Σ w_i e_i², e = x ⊖ x_ref (cost.rs::state_tracking)."""
        value = 0
        for po, to, n in self.linear_offsets():
            for i in range(n):
                value = value + 0.5 * w[to + i] * (x[po + i] - x_ref[po + i]) ** 2
        for po, to in self.orientation_offsets():
            q_ref = ca.DM(x_ref[po:po + 4])
            e = quat_log(qmul(x[po:po + 4], qconj(q_ref)))
            for i in range(3):
                value = value + 0.5 * w[to + i] * e[i] ** 2
        return value

    def input_tracking(self, u, u_ref, w):
        """½ Σ w_j (u − u_ref)_j² (cost.rs::input_tracking)."""
        value = 0
        for i in range(self.nu):
            value = value + 0.5 * w[i] * (u[i] - u_ref[i]) ** 2
        return value

    def complementarity(self, k, x, u):
        """docs/problem.md, section 5 / cost.rs::complementarity (no ½)."""
        w2 = self.wc**2
        value = 0
        for l in range(self.n_ends):
            iu = u_end(l)
            s = self.contacts[k][l]
            if s is None:
                value = value + w2 * u[iu + U_LAMBDA] ** 2
            else:
                origin, normal = self.surfaces[s]
                pl = x[p_end(l):p_end(l) + 3]
                dist = dot(ca.DM(normal), pl - ca.DM(origin))
                value = value + w2 * dist**2
                for i in range(6):
                    value = value + w2 * u[iu + U_VEL + i] ** 2
        return value

    # -- rows (constraint.rs; names as RowLayout::blocks prints them) ------
    def box_rows(self, prefix, p, q, l, pl):
        """The kinematic box of end l at CoM p, base q, end position pl:
        d = R(q)ᵀ (p_l − p), rows d − box_min (x, y, z), box_max − d."""
        end = self.ends[l]
        local = ca.mtimes(rotation_matrix(q).T, pl - p)
        rows = [(f"{prefix}[{i}]", local[i] - end["box_min"][i]) for i in range(3)]
        rows += [(f"{prefix}[{3 + i}]", end["box_max"][i] - local[i]) for i in range(3)]
        return rows

    def wrench_rows(self, prefix, com, x, u, l, s, unit):
        """The friction row and the six moment rows of end l in contact
        with surface s, the CoM at `com`, multiplied by `unit` (1 at the
        start, 1/(m g) at the hull points): f = Sᵀ m λ² (com − p_l − r_l),
        η = Sᵀ m λ² η̂, both times unit, and ς times unit."""
        end, m = self.ends[l], self.mass
        iu = u_end(l)
        lam = u[iu + U_LAMBDA]
        rl = u[iu + U_CMP:iu + U_CMP + 3]
        eta_hat = u[iu + U_MOMENT:iu + U_MOMENT + 3]
        pl = x[p_end(l):p_end(l) + 3]
        gain = m * lam * lam * unit
        frame = ca.DM(self.frames[s])
        f = ca.mtimes(frame.T, (com - pl - rl) * gain)
        eta = ca.mtimes(frame.T, eta_hat * gain)
        smoothing = self.smoothing * unit
        radius = ca.sqrt(f[0] ** 2 + f[1] ** 2 + smoothing**2)
        cx_min, cx_max = end["cop_x"]
        cy_min, cy_max = end["cop_y"]
        moments = [
            eta[0] - cy_min * f[2],
            cy_max * f[2] - eta[0],
            eta[1] + cx_max * f[2],
            -cx_min * f[2] - eta[1],
            eta[2] + self.mu_z * f[2],
            self.mu_z * f[2] - eta[2],
        ]
        rows = [(f"{prefix}friction[0]", self.mu * f[2] - radius)]
        rows += [(f"{prefix}moment[{i}]", g) for i, g in enumerate(moments)]
        return rows

    def extent_rows(self, prefix, l, s, pl):
        """End l inside each edge of surface s's extent: n_iᵀ (q − a_i) −
        margin, q = (x̂ᵀ(p_l − o), ŷᵀ(p_l − o)), a_i vertex i, n_i the
        inward unit normal of edge a_i → a_{i+1} (counter-clockwise)."""
        if self.extents[s] is None:
            return []
        vertices, margin = self.extents[s]
        origin, _ = self.surfaces[s]
        frame = self.frames[s]
        rel = pl - ca.DM(origin)
        q = [dot(ca.DM(frame[:, 0]), rel), dot(ca.DM(frame[:, 1]), rel)]
        rows = []
        for i in range(len(vertices)):
            a, b = vertices[i], vertices[(i + 1) % len(vertices)]
            d = (b - a) / np.linalg.norm(b - a)
            n = (-d[1], d[0])
            rows.append((f"{prefix}[{i}]",
                         n[0] * (q[0] - a[0]) + n[1] * (q[1] - a[1]) - margin))
        return rows

    def hull_coefficients(self, ls, tau):
        """(α, β) of the hull points p + α v + β a₀ (hull.rs, docs/problem.md
        section 5): per piece [s_a, s_b] of width τ/K, the meeting point of
        the end tangents T = p(s_a) + (tanh(λ̄ h)/λ̄) v(s_a), h = (s_b − s_a)/2,
        then p(s_b). With p(s) = p + s₁ v + c₂ a₀ and v(s) = C v + s₁ a₀:
        α = s₁(s_a) + t C(s_a), β = c₂(s_a) + t s₁(s_a), t = s₁(h)/C(h)."""
        out = []
        K = self.hull_pieces
        c_h, _, s1_h, _ = hyperbolic(ls, tau * (0.5 / K))
        t = s1_h / c_h
        for i in range(K):
            c_a, _, s1_a, c2_a = hyperbolic(ls, tau * (i / K))
            _, _, s1_b, c2_b = hyperbolic(ls, tau * ((i + 1) / K))
            out.append((s1_a + t * c_a, c2_a + t * s1_a))
            out.append((s1_b, c2_b))
        return out

    def aggregates(self, x, u):
        """(λ̄², a₀) of the interval (wrench.rs)."""
        p = x[P_COM:P_COM + 3]
        ls = self.epsilon**2
        a0 = p * self.epsilon**2 - ca.DM([0, 0, self.gravity])
        for l in range(self.n_ends):
            iu = u_end(l)
            lsq = u[iu + U_LAMBDA] ** 2
            ls = ls + lsq
            a0 = a0 + (p - x[p_end(l):p_end(l) + 3] - u[iu + U_CMP:iu + U_CMP + 3]) * lsq
        return ls, a0

    def constraint_rows(self, k, x, u):
        """[(name, g)] of the active rows g ≥ 0 of interval k in the order of
        constraint.rs::evaluate, but for the box samples (box_sample_rows):
        the start's, then with the rows inside the intervals on, the wrench
        rows at the hull points and the extent at the interval's end. The
        placeholder rows of an end in the air (g = 1) and the extent rows
        past a surface's edges are left out, as in constraint_row_active."""
        tau = u[U_TAU]
        rows = [("duration[0]", tau - self.duration[0]), ("duration[1]", self.duration[1] - tau)]
        p, q = x[P_COM:P_COM + 3], x[P_BASE:P_BASE + 4]
        contacts = self.contacts[k]
        for l in range(self.n_ends):
            pl = x[p_end(l):p_end(l) + 3]
            rows += self.box_rows(f"ends[{l}].box", p, q, l, pl)
            s = contacts[l]
            if s is None:
                continue
            lam = u[u_end(l) + U_LAMBDA]
            rows += [(f"ends[{l}].stiffness[0]", lam),
                     (f"ends[{l}].stiffness[1]", self.stiffness_max - lam)]
            rows += self.wrench_rows(f"ends[{l}].", p, x, u, l, s, 1.0)
        for l in range(self.n_ends):
            if contacts[l] is not None:
                rows += self.extent_rows(f"ends[{l}].extent", l, contacts[l],
                                         x[p_end(l):p_end(l) + 3])
        if not self.interior_rows:
            return rows
        ls, a0 = self.aggregates(x, u)
        v = x[P_VEL:P_VEL + 3]
        hull = [p + v * alpha + a0 * beta for alpha, beta in self.hull_coefficients(ls, tau)]
        unit = 1.0 / (self.mass * abs(self.gravity))
        for l in range(self.n_ends):
            if contacts[l] is None:
                continue
            for j, com in enumerate(hull):
                rows += self.wrench_rows(f"ends[{l}].hull[{j}].", com, x, u, l, contacts[l], unit)
        for l in range(self.n_ends):
            if contacts[l] is not None:
                iu = u_end(l)
                at_end = x[p_end(l):p_end(l) + 3] + u[iu + U_VEL:iu + U_VEL + 3] * tau
                rows += self.extent_rows(f"ends[{l}].extent_at_end", l, contacts[l], at_end)
        return rows

    def box_sample_rows(self, x, u):
        """[(name, g)] of every end's box rows at the M box samples of the
        interval (docs/problem.md, section 5): per BOX_SAMPLE_STATES, the
        state x(s_j) of the transition over s_j, or the CoM, base sub-step
        orientation and end p_l + s v_l at the sub-step boundaries."""
        tau = u[U_TAU]
        M = self.box_sample_count()
        states = []  # (s, p(s), q(s), x) per sample
        if self.box_sample_states == "transition":
            for j in range(M):
                sj = tau * ((j + 1) / M)
                xs = self.transition(x, ca.vertcat(sj, u[1:]))
                states.append((xs[P_COM:P_COM + 3], xs[P_BASE:P_BASE + 4],
                               [xs[p_end(l):p_end(l) + 3] for l in range(self.n_ends)]))
        else:
            quats = []
            self.transition(x, u, substeps=quats)
            ls, a0 = self.aggregates(x, u)
            v = x[P_VEL:P_VEL + 3]
            for j in range(M):
                sj = tau * ((j + 1) / M)
                _, _, s1, c2 = hyperbolic(ls, sj)
                ends = [x[p_end(l):p_end(l) + 3] + u[u_end(l) + U_VEL:u_end(l) + U_VEL + 3] * sj
                        for l in range(self.n_ends)]
                states.append((x[P_COM:P_COM + 3] + v * s1 + a0 * c2, quats[j], ends))
        rows = []
        for l in range(self.n_ends):
            for j, (ps, qs, ends) in enumerate(states):
                rows += self.box_rows(f"ends[{l}].box_at[{j}]", ps, qs, l, ends[l])
        return rows

    @staticmethod
    def barrier(g, d):
        """The relaxed log barrier B_δ (barrier.rs), C², smooth for IPOPT."""
        s = (g - 2 * d) / d
        return ca.if_else(g >= d, -ca.log(ca.fmax(g, d)), 0.5 * s * s - 0.5 - math.log(d))

    def barrier_multiplier(self, g):
        """w (−B_δ′(g)) of the last stage's barrier, numerically."""
        w, d = self.last_weight, self.last_threshold
        return w / g if g >= d else -w * (g - 2 * d) / (d * d)

    def cost_parts(self, xs, us):
        """(task, complementarity) for states xs[0..N], inputs us[0..N-1]."""
        task, compl = 0, 0
        for k in range(self.N):
            task = task + self.state_tracking(xs[k], self.x_ref[k], self.w_state)
            task = task + self.input_tracking(us[k], self.u_ref[k], self.w_input)
            compl = compl + self.complementarity(k, xs[k], us[k])
        task = task + self.state_tracking(xs[self.N], self.x_ref[self.N], self.w_terminal)
        return task, compl

    def forces(self, xs, us):
        """Per interval, per end: the world force m λ² (p − p_l − r) at the
        interval's start (wrench.rs::end_wrench), numerically."""
        out = []
        for k in range(self.N):
            x, u = xs[k], us[k]
            per_end = []
            for l in range(self.n_ends):
                iu = u_end(l)
                lam = u[iu + U_LAMBDA]
                rl = u[iu + U_CMP:iu + U_CMP + 3]
                pl = x[p_end(l):p_end(l) + 3]
                per_end.append(self.mass * lam * lam * (x[P_COM:P_COM + 3] - pl - rl))
            out.append(per_end)
        return out

    # -- numeric helpers -----------------------------------------------------
    def state_difference(self, a, b):
        """‖a ⊖ b‖_∞ in tangent coordinates."""
        worst = 0.0
        for po, _, n in self.linear_offsets():
            worst = max(worst, np.max(np.abs(a[po:po + n] - b[po:po + n])))
        for po, _ in self.orientation_offsets():
            e = quat_log_np(quat_mul_np(a[po:po + 4], quat_conj_np(b[po:po + 4])))
            worst = max(worst, np.max(np.abs(e)))
        return worst

    def gaps(self, xs, us):
        """max_k ‖f(x_k, u_k) ⊖ x_{k+1}‖_∞ in tangent coordinates, numerically."""
        worst = 0.0
        for k in range(self.N):
            nxt = np.array(self.f(xs[k], us[k])).ravel()
            tgt = xs[k + 1]
            for po, _, n in self.linear_offsets():
                worst = max(worst, np.max(np.abs(nxt[po:po + n] - tgt[po:po + n])))
            for po, _ in self.orientation_offsets():
                e = quat_log_np(quat_mul_np(nxt[po:po + 4], quat_conj_np(tgt[po:po + 4])))
                worst = max(worst, np.max(np.abs(e)))
        return worst


def quat_mul_np(a, b):
    wa, va, wb, vb = a[0], a[1:], b[0], b[1:]
    return np.concatenate([[wa * wb - va.dot(vb)], wa * vb + wb * va + np.cross(va, vb)])


def quat_conj_np(q):
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_log_np(q):
    w, v = q[0], q[1:]
    if w < 0:
        w, v = -w, -v
    s = np.linalg.norm(v)
    return v * (2 / w * (1 - s * s / (3 * w * w)) if s < 1e-8 else 2 * math.atan2(s, w) / s)




# --------------------------------------------------------------------------
# The NLP
# --------------------------------------------------------------------------
class Nlp:
    """Variables w = (u_0, x_1, u_1, x_2, ..., u_{N-1}, x_N); equality
    constraints f(x_k, u_k) − x_{k+1} = 0; with rows = "hard" the active
    rows that depend on w as inequalities g ≥ 0 and the objective J, with
    rows = "barrier" no inequalities and the objective J + w Σ B_δ(g)
    (w, δ: the last stage's barrier).

    The graph is CasADi MX calling SX functions: the transition f and the
    box samples' rows (each a whole transition per sample) are one function
    each, shared by every interval, and each interval's cost and other rows
    one function of its own, so that the exact Hessian is built per piece."""

    def __init__(self, model, rows):
        self.model, self.rows_mode = model, rows
        N, nx, nu = model.N, model.nx, model.nu
        self.w = ca.MX.sym("w", N * (nu + nx))
        step = nu + nx
        self.U = [self.w[k * step:k * step + nu] for k in range(N)]
        self.X = [self.w[k * step + nu:(k + 1) * step] for k in range(N)]
        xs = [ca.DM(model.x0)] + self.X
        xsym, usym = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
        boxes = None
        if model.interior_rows:
            box_rows = model.box_sample_rows(xsym, usym)
            box_labels = [name for name, _ in box_rows]
            boxes = ca.Function("box_samples", [xsym, usym], [ca.vertcat(*[g for _, g in box_rows])])
        row_exprs, self.row_labels, free, costs = [], [], [], []
        n_rows = 0
        for k in range(N):
            knot_rows = model.constraint_rows(k, xsym, usym)
            cost = model.state_tracking(xsym, model.x_ref[k], model.w_state)
            cost = cost + model.input_tracking(usym, model.u_ref[k], model.w_input)
            compl = model.complementarity(k, xsym, usym)
            knot = ca.Function(f"knot{k}", [xsym, usym],
                               [cost, compl, ca.vertcat(*[g for _, g in knot_rows])])
            task_k, compl_k, g_k = knot(xs[k], self.U[k])
            costs.append((task_k, compl_k))
            row_exprs.append(g_k)
            # Rows of knot 0 that depend on x_0 alone are constants.
            for i, (name, g) in enumerate(knot_rows):
                self.row_labels.append(f"k={k} {name}")
                if k > 0 or ca.depends_on(g, usym):
                    free.append(n_rows + i)
            n_rows += len(knot_rows)
            if boxes is not None:
                row_exprs.append(boxes(xs[k], self.U[k]))
                self.row_labels += [f"k={k} {name}" for name in box_labels]
                free += list(range(n_rows, n_rows + len(box_labels)))
                n_rows += len(box_labels)
        terminal = ca.Function("terminal", [xsym], [
            model.state_tracking(xsym, model.x_ref[N], model.w_terminal)])
        task = sum(c[0] for c in costs) + terminal(xs[N])
        compl = sum(c[1] for c in costs)
        all_rows = ca.vertcat(*row_exprs)
        self.rows = ca.Function("rows", [self.w], [all_rows])
        self.free = free
        free_rows = all_rows[free]
        barrier = ca.sum1(model.last_weight * model.barrier(all_rows, model.last_threshold))
        self.parts = ca.Function("parts", [self.w], [task, compl, barrier])
        self.n_dyn = N * nx
        self.dynamics = ca.vertcat(*[model.f(xs[k], self.U[k]) - self.X[k] for k in range(N)])
        if rows == "hard":
            self.f = task + compl
            self.g = ca.vertcat(self.dynamics, free_rows)
            self.row_multipliers = ca.MX.sym("z", len(self.free))
            # Φ = objective − Σ z_i g_i (the row part of the Lagrangian).
            phi = self.f - ca.dot(self.row_multipliers, free_rows)
        else:
            self.f = task + compl + barrier
            self.g = self.dynamics
            self.row_multipliers = ca.MX.sym("z", 0)
            phi = self.f
        self.grad_phi = ca.Function(
            "grad_phi", [self.w, self.row_multipliers], [ca.gradient(phi, self.w)])

    def pack(self, states, inputs):
        return np.concatenate([np.concatenate([inputs[k], states[k + 1]])
                               for k in range(self.model.N)])

    def unpack(self, w):
        w = np.asarray(w).ravel()
        m = self.model
        step = m.nu + m.nx
        inputs = [w[k * step:k * step + m.nu] for k in range(m.N)]
        states = [m.x0] + [w[k * step + m.nu:(k + 1) * step] for k in range(m.N)]
        return states, inputs

    def bounds(self):
        """Unbounded variables; dynamics = 0; hard rows in [0, ∞)."""
        n_x, n_g = self.w.numel(), self.g.numel()
        ubg = np.zeros(n_g)
        ubg[self.n_dyn:] = np.inf
        return {"lbx": np.full(n_x, -np.inf), "ubx": np.full(n_x, np.inf),
                "lbg": np.zeros(n_g), "ubg": ubg}

    def multiplier_estimate(self, w):
        """(lam_g0 in CasADi's sign convention, L = f + lam_gᵀ g, and the
        largest |∇Φ + J_dynᵀ λ| that remains) at the point w: the hard
        rows' z_i of the last stage's barrier, and the dynamics multipliers
        λ = argmin ‖∇Φ + J_dynᵀ λ‖₂ by a sparse QR factorisation of the
        augmented system [I J_dynᵀ; J_dyn 0]. (The backward recursion
        λ_k = ∇_{x_{k+1}} Φ + F_xᵀ λ_{k+1} alone is exact in exact arithmetic
        but amplifies rounding by the transition's growth, ~40 per stance
        interval.)"""
        m = self.model
        if self.rows_mode == "hard":
            g = np.array(self.rows(w)).ravel()[self.free]
            z = np.array([m.barrier_multiplier(v) for v in g])
        else:
            z = np.zeros(0)
        r = ca.DM(self.grad_phi(w, z))
        jac = ca.Function("jac_dyn", [self.w], [ca.jacobian(self.dynamics, self.w)])(w)
        n_w = self.w.numel()
        aug = ca.blockcat([[ca.DM.eye(n_w), jac.T],
                           [jac, ca.DM(self.n_dyn, self.n_dyn)]])
        sol = ca.solve(aug, ca.vertcat(-r, ca.DM.zeros(self.n_dyn)), "qr")
        lam = np.array(sol[n_w:]).ravel()
        residual = np.array(r + ca.mtimes(jac.T, ca.DM(lam))).ravel()
        return np.concatenate([lam, -z]), float(np.max(np.abs(residual)))

    def solver(self, hessian, log_file, max_iter, extra):
        opts = {
            "ipopt.tol": 1e-8,
            "ipopt.max_iter": max_iter,
            "ipopt.print_level": 5,
            "ipopt.hessian_approximation": hessian,
            "print_time": True,
            # Without the rows inside the intervals the whole NLP is expanded
            # into one SX graph (fastest to evaluate); with them it stays MX,
            # calling the shared box-sample function (a whole transition per
            # sample), which expanded would be ~17 times the transitions' graph.
            "expand": not self.model.interior_rows,
        }
        if log_file:
            opts["ipopt.output_file"] = log_file
            opts["ipopt.file_print_level"] = 5
            opts["ipopt.print_level"] = 0
        opts.update({"ipopt." + k: v for k, v in extra.items()})
        nlp = {"x": self.w, "f": self.f, "g": self.g}
        return ca.nlpsol("ipopt_sbcd", "ipopt", nlp, opts)


def load_solution(path, model):
    sol = json.load(open(path))
    if sol.get("format") not in SOLUTION_FORMATS:
        sys.exit(f"{path}: not an {' or '.join(SOLUTION_FORMATS)} file")
    states = [flat_state(s) for s in sol["states"]]
    inputs = [flat_input(u) for u in sol["inputs"]]
    if len(states) != model.N + 1 or len(inputs) != model.N:
        sys.exit(f"{path}: {len(states)} states / {len(inputs)} inputs, expected N = {model.N}")
    return sol, states, inputs


def min_abs_w(model, states):
    """Smallest |w| of q ⊗ q_ref⁻¹ over all orientations: Log (ours and
    quat_log, both even in q) is singular where w = 0 (a 180° error)."""
    worst = 1.0
    for k, x in enumerate(states):
        for po, _ in model.orientation_offsets():
            r = quat_mul_np(x[po:po + 4], quat_conj_np(model.x_ref[k][po:po + 4]))
            worst = min(worst, abs(r[0]) / np.linalg.norm(r))
    return worst


def figures(nlp, w):
    """J's parts, the largest gap and the smallest active row at the point w."""
    model = nlp.model
    task, compl, barrier = (float(v) for v in nlp.parts(w))
    states, inputs = nlp.unpack(w)
    rows = np.array(nlp.rows(w)).ravel()
    i = int(np.argmin(rows)) if rows.size else None
    out = {
        "J": task + compl,
        "task": task,
        "complementarity": compl,
        "barrier": barrier if nlp.rows_mode == "barrier" else None,
        "objective": task + compl + (barrier if nlp.rows_mode == "barrier" else 0.0),
        "max_gap": model.gaps(states, inputs),
        "min_row": float(rows[i]) if i is not None else math.inf,
        "min_row_at": nlp.row_labels[i] if i is not None else None,
    }
    return out, barrier


INTERIOR_BLOCKS = (".hull[", ".box_at[", ".extent_at_end[")


def interior_figures(nlp, w):
    """The smallest row inside the intervals by kind, at the point w: the
    friction and moment rows at the hull points (in units of m g: the
    friction row times m g is in N, a moment row is in m), the box samples
    and the extent at the interval's end (m). None when the rows are off."""
    model = nlp.model
    if not model.interior_rows:
        return None
    rows = np.array(nlp.rows(w)).ravel()
    kinds = {"hull_friction": ".friction[", "hull_moment": ".moment[", "box": ".box_at[",
             "extent_at_end": ".extent_at_end["}
    out = {}
    for kind, tag in kinds.items():
        picked = [(v, label) for v, label in zip(rows, nlp.row_labels)
                  if tag in label and any(b in label for b in INTERIOR_BLOCKS)]
        if picked:
            v, label = min(picked)
            out[kind] = {"min": float(v), "at": label, "violation": max(0.0, -float(v))}
    if "hull_friction" in out:
        out["hull_friction"]["violation_N"] = out["hull_friction"]["violation"] * model.mass * abs(
            model.gravity)
    out["max_violation"] = max(o["violation"] for o in out.values())
    return out


def compare_rows(nlp, w, path):
    """Our rows at the point w against the Rust rows at the same plan (the
    `NAME-rows.json` of `examples/inside_intervals.rs --out`): the largest
    difference over the rows both have, and the rows only one side has
    (active in Rust, or in this script)."""
    theirs = json.load(open(path))
    if theirs.get("format") != "sbcd-rows/1":
        sys.exit(f"{path}: not an sbcd-rows/1 file (examples/inside_intervals.rs --out)")
    if bool(theirs["interior_rows"]) != nlp.model.interior_rows:
        sys.exit(f"{path}: interior_rows = {theirs['interior_rows']}, the problem here "
                 f"{nlp.model.interior_rows}")
    ours = dict(zip(nlp.row_labels, np.array(nlp.rows(w)).ravel()))
    worst, worst_at, only_theirs, compared = 0.0, None, [], 0
    names = theirs["names"]
    for k, interval in enumerate(theirs["intervals"]):
        for name, value, active in zip(names, interval["values"], interval["active"]):
            if not active:
                continue
            label = f"k={k} {name}"
            if label not in ours:
                only_theirs.append(label)
                continue
            compared += 1
            d = abs(ours.pop(label) - value) / max(1.0, abs(value))
            if d > worst:
                worst, worst_at = d, label
    return {"compared": compared, "max_rel_difference": worst, "at": worst_at,
            "only_rust": only_theirs, "only_here": sorted(ours)}


def finite(v):
    """JSON without NaN/Infinity: non-finite numbers become null."""
    if isinstance(v, dict):
        return {k: finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [finite(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def ipopt_value(text):
    """An --ipopt-option value: int, float or string."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("problem", help="sbcd-problem/2 (or /1) file")
    ap.add_argument("--solution", help="our solution file (sbcd-solution/2 or /1) to check against")
    ap.add_argument(
        "--rows", choices=["hard", "barrier"],
        help="hard: the active rows as NLP inequalities g >= 0, no barrier (the default for "
        "interior-point files); barrier: no inequalities, the last stage's barrier in the "
        "objective (the default for fixed-mode and sbcd-problem/1 files)")
    ap.add_argument(
        "--interior-rows", choices=["file", "on", "off"], default="file",
        help="the rows inside the intervals (docs/problem.md, section 5): as the problem "
        "file's interior_rows says (default off), or on or off whatever it says")
    ap.add_argument(
        "--box-sample-states", choices=BOX_SAMPLE_STATES, default="transition",
        help="the box samples' states: the transition over s_j = (j+1) tau/M, M = "
        f"{BOX_SAMPLES} (transition, main's definition), or the interval's own rotation "
        "sub-step boundaries, M = n_div (substeps)")
    ap.add_argument(
        "--rows-at",
        help="the Rust rows at the --solution plan (NAME-rows.json of "
        "examples/inside_intervals.rs --out): compared with this script's rows there")
    ap.add_argument("--hessian", choices=["exact", "limited-memory"], default="exact")
    ap.add_argument(
        "--init", default="reference",
        help="reference (our solver's default guess), solution (the --solution file), "
        "or the path of any solution-format file, e.g. an unconverged iterate of "
        "`sbcd solve --max-iter K`; other than reference, IPOPT is warm-started "
        "with multiplier estimates")
    ap.add_argument("--json", action="store_true", help="one JSON object of the figures on stdout")
    ap.add_argument("--log", help="write IPOPT's iteration log here instead of stderr")
    ap.add_argument("--max-iter", type=int, default=3000)
    ap.add_argument("--ipopt-option", action="append", default=[], metavar="KEY=VALUE",
                    help="any further IPOPT option (repeatable), applied last")
    args = ap.parse_args()

    # IPOPT and CasADi print to stdout: point it at stderr, keep stdout for the JSON.
    sys.stdout.flush()
    json_fd = os.dup(1)
    os.dup2(2, 1)

    t0 = time.perf_counter()
    model = Model(json.load(open(args.problem)))
    if args.interior_rows != "file":
        model.interior_rows = args.interior_rows == "on"
    model.box_sample_states = args.box_sample_states
    rows_mode = args.rows or ("hard" if model.barrier_mode == "interior-point" else "barrier")
    nlp = Nlp(model, rows_mode)
    n_constant = len(nlp.row_labels) - len(nlp.free)
    say(f"problem {args.problem} ({model.version}, {model.barrier_mode} barrier): N = {model.N}, "
        f"{model.n_ends} ends, {nlp.w.numel()} variables, {nlp.n_dyn} dynamics equalities, "
        f"{len(nlp.row_labels)} active rows (built in {time.perf_counter() - t0:.1f} s)")
    if model.interior_rows:
        say(f"rows inside the intervals on: {2 * model.hull_pieces} hull points (K = "
            f"{model.hull_pieces}), {model.box_sample_count()} box samples "
            f"({model.box_sample_states}), the extent at the interval's end")
    if rows_mode == "hard":
        say(f"rows hard: {len(nlp.free)} inequalities g >= 0 ({n_constant} constant rows of "
            f"x_0 left out), no barrier in the objective")
    else:
        say(f"rows barrier: objective J + {model.last_weight:g} Σ B_δ(g), δ = {model.last_threshold:g}")
    out = {
        "problem": args.problem,
        "format": model.version,
        "barrier_mode": model.barrier_mode,
        "rows": rows_mode,
        "init": args.init,
        "hessian": args.hessian,
        "N": model.N,
        "variables": nlp.w.numel(),
        "equalities": nlp.n_dyn,
        "inequalities": nlp.g.numel() - nlp.n_dyn,
        "barrier_weight": model.last_weight if rows_mode == "barrier" else None,
        "barrier_threshold": model.last_threshold if rows_mode == "barrier" else None,
        "interior_rows": model.interior_rows,
        "box_sample_states": model.box_sample_states if model.interior_rows else None,
        "box_samples": model.box_sample_count() if model.interior_rows else None,
        "hull_pieces": model.hull_pieces if model.interior_rows else None,
    }

    ours = None
    if args.solution:
        ours = load_solution(args.solution, model)
        sol, s_ours, u_ours = ours
        w_ours = nlp.pack(s_ours, u_ours)
        at_ours, barrier_ours = figures(nlp, w_ours)
        c = sol["cost"]
        total = at_ours["J"] + (barrier_ours if model.barrier_mode == "fixed" else 0.0)
        rel = (total - c["total"]) / max(1.0, abs(c["total"]))
        say(f"\n== model check at our solution ({args.solution}, {sol['status']}, "
            f"{sol['iterations']} iterations)")
        say(f"  max dynamics gap of the CasADi transition at our knots: {at_ours['max_gap']:.3e}")
        say(f"  J at our solution:  {total:.12f}   (task {at_ours['task']:.12f}, "
            f"complementarity {at_ours['complementarity']:.12f}"
            f"{f', barrier {barrier_ours:.12f}' if model.barrier_mode == 'fixed' else ''})")
        say(f"  our cost.total:     {c['total']:.12f}   (task {c['task']:.12f}, "
            f"complementarity {c['complementarity']:.12f})")
        say(f"  relative difference: {rel:.2e}")
        say(f"  last stage's barrier {barrier_ours:.12e} (w = {model.last_weight:g}, "
            f"δ = {model.last_threshold:g}), our cost.limit {c['limit']:.12e}")
        say(f"  smallest active row {at_ours['min_row']:.3e} ({at_ours['min_row_at']})")
        inside_ours = interior_figures(nlp, w_ours)
        if inside_ours is not None:
            say(f"  smallest rows inside the intervals: " + "; ".join(
                f"{k} {v['min']:.3e} ({v['at']})" for k, v in inside_ours.items()
                if isinstance(v, dict)))
        if args.rows_at:
            rows_check = compare_rows(nlp, w_ours, args.rows_at)
            say(f"  rows against the Rust rows ({args.rows_at}): {rows_check['compared']} "
                f"compared, largest difference {rows_check['max_rel_difference']:.3e} of "
                f"max(1, |g|) ({rows_check['at']}); {len(rows_check['only_rust'])} active "
                f"in Rust only, {len(rows_check['only_here'])} here only")
            for label in (rows_check["only_rust"] + rows_check["only_here"])[:10]:
                say(f"    unmatched: {label}")
            out["rows_check"] = rows_check
        out["check"] = {
            "inside": inside_ours,
            "max_gap": at_ours["max_gap"],
            "J": total,
            "total_ours": c["total"],
            "rel_difference": rel,
            "barrier": barrier_ours,
            "limit_ours": c["limit"],
            "min_row": at_ours["min_row"],
        }

    if args.init == "solution":
        if ours is None:
            sys.exit("--init solution needs --solution")
        s_init, u_init = ours[1], ours[2]
    elif args.init != "reference":
        start = load_solution(args.init, model)
        s_init, u_init = start[1], start[2]
        say(f"\n== start: {args.init} ({start[0]['status']}, {start[0]['iterations']} iterations "
            f"of ours, cost {start[0]['cost']['total']:.9f}, max gap {model.gaps(s_init, u_init):.2e})")
    else:
        # reference_guess (problem.rs): reference states, x_0 = initial state.
        s_init = [model.x0] + model.x_ref[1:]
        u_init = model.u_ref
    w_init = nlp.pack(s_init, u_init)

    extra, start_args = {}, {}
    if args.init != "reference":
        lam_g, stationarity = nlp.multiplier_estimate(w_init)
        start_args["lam_g0"] = lam_g
        extra["warm_start_init_point"] = "yes"
        if rows_mode == "hard":
            extra["mu_init"] = model.last_weight
            for key in ("bound_push", "bound_frac", "slack_bound_push", "slack_bound_frac",
                        "mult_bound_push"):
                extra["warm_start_" + key] = 1e-10
        z = -lam_g[nlp.n_dyn:]
        say(f"\n== start multipliers: dynamics by least squares (max |λ| "
            f"{np.max(np.abs(lam_g[:nlp.n_dyn])):.3e})"
            + (f", rows z = w (−B′(g)) in [{z.min():.3e}, {z.max():.3e}]" if z.size else "")
            + f"; stationarity max |∇Φ + J_dynᵀ λ| = {stationarity:.3e}")
        out["start"] = {"stationarity": stationarity}
    for item in args.ipopt_option:
        key, _, value = item.partition("=")
        extra[key] = ipopt_value(value)
    out["ipopt_options"] = extra

    t1 = time.perf_counter()
    solver = nlp.solver(args.hessian, args.log, args.max_iter, extra)
    say(f"\n== IPOPT ({args.hessian} Hessian, rows {rows_mode}, from the {args.init} guess"
        f"{', ' + str(extra) if extra else ''}); solver built in {time.perf_counter() - t1:.1f} s")
    res = solver(x0=w_init, **nlp.bounds(), **start_args)
    sys.stdout.flush()
    stats = solver.stats()
    w_final = np.array(res["x"]).ravel()
    states, inputs = nlp.unpack(w_final)
    fig, _ = figures(nlp, w_final)
    ip = {
        "status": stats["return_status"],
        "success": bool(stats["success"]),
        "iterations": int(stats["iter_count"]),
        "t_wall_s": stats.get("t_wall_total"),
        "t_proc_s": stats.get("t_proc_total"),
    }
    out["ipopt"] = ip
    out.update(fig)
    say(f"  status:      {ip['status']} (success = {ip['success']})")
    say(f"  iterations:  {ip['iterations']}")
    say(f"  time:        {ip['t_wall_s']:.3f} s wall, {ip['t_proc_s']:.3f} s CPU in the solve "
        f"(callbacks, wall: f {stats.get('t_wall_nlp_f', 0):.3f}, g {stats.get('t_wall_nlp_g', 0):.3f}, "
        f"grad_f {stats.get('t_wall_nlp_grad_f', 0):.3f}, jac_g {stats.get('t_wall_nlp_jac_g', 0):.3f}, "
        f"hess_l {stats.get('t_wall_nlp_hess_l', 0):.3f})")
    say(f"  J = task + complementarity: {fig['J']:.12f}   (task {fig['task']:.9f}, "
        f"complementarity {fig['complementarity']:.9f})")
    if rows_mode == "barrier":
        say(f"  barrier {fig['barrier']:.12f}, objective {fig['objective']:.12f}")
    say(f"  IPOPT's objective value: {float(res['f']):.12f}")
    say(f"  max dynamics gap (tangent, ∞-norm): {fig['max_gap']:.3e}")
    say(f"  smallest active row: {fig['min_row']:.3e} ({fig['min_row_at']})")
    inside = interior_figures(nlp, w_final)
    out["inside"] = inside
    if inside is not None:
        say(f"  rows inside the intervals, largest violation {inside['max_violation']:.3e}: " +
            "; ".join(f"{k} {v['min']:.3e} ({v['at']})" for k, v in inside.items()
                      if isinstance(v, dict)))
    say(f"  smallest |w| of q ⊗ q_ref⁻¹ (0 = a 180° orientation error): {min_abs_w(model, states):.6f}")
    forces = model.forces(states, inputs)
    say("  forces at the interval starts [N]: "
        + "; ".join(f"k={k} " + " ".join("(" + ", ".join(f"{v:.3f}" for v in f) + ")" for f in fk)
                    for k, fk in enumerate(forces[:2])) + (" ..." if model.N > 2 else ""))
    if ours is not None:
        sol, s_ours, u_ours = ours
        c = sol["cost"]
        j_ours = c["task"] + c["complementarity"]
        obj_ours = j_ours + (c["limit"] if rows_mode == "barrier" else 0.0)
        f_ours = model.forces(s_ours, u_ours)
        cmp = {
            "J": j_ours,
            "total": c["total"],
            "rel_J_difference": (fig["J"] - j_ours) / max(1.0, abs(j_ours)),
            "rel_objective_difference": (fig["objective"] - obj_ours) / max(1.0, abs(obj_ours)),
            "max_state_difference": max(model.state_difference(a, b) for a, b in zip(states, s_ours)),
            "max_input_difference": max(float(np.max(np.abs(a - b))) for a, b in zip(inputs, u_ours)),
            "max_force_difference": max(float(np.max(np.abs(a - b)))
                                        for fa, fb in zip(forces, f_ours) for a, b in zip(fa, fb)),
        }
        out["ours"] = cmp
        say("\n== against our solution")
        say(f"  our J {j_ours:.12f} (cost.total {c['total']:.12f}), IPOPT's {fig['J']:.12f}, "
            f"relative difference {cmp['rel_J_difference']:.3e}")
        if rows_mode == "barrier":
            say(f"  objective: ours {obj_ours:.12f}, IPOPT's {fig['objective']:.12f}, "
                f"relative difference {cmp['rel_objective_difference']:.3e}")
        say(f"  max |Δx| (tangent) {cmp['max_state_difference']:.3e}, max |Δu| "
            f"{cmp['max_input_difference']:.3e}, max |Δf| {cmp['max_force_difference']:.3e} N")
        say("  durations  ours:  " + " ".join(f"{u[U_TAU]:.4f}" for u in u_ours))
        say("  durations  IPOPT: " + " ".join(f"{u[U_TAU]:.4f}" for u in inputs))
    if args.json:
        os.write(json_fd, (json.dumps(finite(out)) + "\n").encode())


if __name__ == "__main__":
    main()
