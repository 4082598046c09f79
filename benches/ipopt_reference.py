"""Solves an instantiated SBCD problem (SPEC section 8, `sbcd-problem/1`) with
CasADi + IPOPT, the seed's own method, as a reference for our iLQR/DDP solver.

    pip install casadi            # tested with casadi 3.8.2
    cargo build --release -p sbcd-cli
    ./target/release/sbcd solve data/tasks/walk.json \
        --export-problem /tmp/walk-problem.json --out /tmp/walk-solution.json --force
    python3 benches/ipopt_reference.py /tmp/walk-problem.json \
        [--solution /tmp/walk-solution.json] [--hessian exact|limited-memory] \
        [--init reference|solution|ITERATE.json] [--interior] [--log FILE] [--max-iter N]

The nonlinear program is the same one our solver minimises (SPEC sections
1-4, with crates/model and crates/solver as the ground truth):

- decision variables: the states x_1 ... x_N (x_0 is the problem's fixed
  initial state) and the inputs u_0 ... u_{N-1}, in the flat point layout of
  crates/model/src/layout.rs (quaternions kept as their 4 entries);
- equality constraints (multiple shooting): x_{k+1} = f(x_k, u_k), the
  closed-form transition of crates/model/src/transition.rs, including the
  n_div base-rotation sub-steps; the quaternion updates are products of unit
  quaternions, so every feasible point has unit quaternions;
- objective: task tracking (orientations through Log(q ⊗ q_ref⁻¹)) +
  complementarity + w_b Σ B(g_i) with the relaxed log barrier B of
  crates/solver/src/barrier.rs (threshold δ and optional saturation g_s of
  the problem file), over the active constraint rows of
  crates/model/src/ocp/constraint.rs. The barrier
  is part of the objective: IPOPT sees no inequality constraints at all.

Every function that our code switches to a series near a singular point
(S/λ̄, (C − 1)/λ̄², Exp, Log) is written here as a smooth `if_else` of a
series and a guarded closed form, so that exact Hessians exist at flight
(λ̄ → ε) and at zero rotations.

Before solving, the script checks the model against a solution file of
ours when one is given (--solution): the gaps of the CasADi transition at
our knots (should be ~1e-12) and the objective at our solution against the
cost our solver reports (should agree to ~1e-9 relative). Then it runs
IPOPT from our solver's default initial guess (`reference_guess` in
crates/model/src/ocp/problem.rs: the reference states with x_0 replaced by
the initial state, and the reference inputs), or from our solution
(--init solution: IPOPT should stop within a few iterations at our cost),
or from any solution-format file (--init FILE, e.g. an unconverged iterate
written by `sbcd solve --max-iter K --out FILE`), and prints status,
iterations, IPOPT's wall time, the objective, the largest dynamics gap and a
comparison with our solution. With --init other than reference, IPOPT's
least-squares multiplier estimate is kept (constr_mult_init_max = 1e8; by
default it is dropped above 1000); every other IPOPT option is its default
except tol = 1e-8, max_iter (3000) and the Hessian choice.

--interior (not the default) is a reformulation with the same optimum: the
barrier's arguments become slack variables s ≥ 0 (see Nlp).
"""

import argparse
import json
import math
import sys
import time

import casadi as ca
import numpy as np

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


class Model:
    """The problem's numbers and the CasADi functions built from them."""

    def __init__(self, problem):
        if problem.get("format") != "sbcd-problem/1":
            sys.exit(f"not an sbcd-problem/1 file (format = {problem.get('format')!r})")
        self.problem = problem
        robot = problem["robot"]
        self.mass = float(robot["mass"])
        self.inertia = np.array(robot["inertia"], dtype=float)
        self.inertia_inv = np.linalg.inv(self.inertia)
        self.lhat = np.array(robot["momentum_offset"], dtype=float)
        self.gravity = float(robot.get("gravity", 9.81))
        self.epsilon = float(problem["model"]["epsilon"])
        self.n_div = int(problem["model"]["rotation_substeps"])
        self.ends = problem["ends"]
        self.n_ends = len(self.ends)
        self.nx, self.ndx, self.nu = nx_of(self.n_ends), ndx_of(self.n_ends), nu_of(self.n_ends)
        self.surfaces = [
            (np.array(s["origin"], float), np.array(s["normal"], float))
            for s in problem["surfaces"]
        ]
        self.frames = [self.surface_frame(n) for _, n in self.surfaces]
        lim = problem["limits"]
        self.duration = lim["duration"]
        self.stiffness_max = lim["stiffness_max"]
        self.mu = lim["friction"]
        self.mu_z = lim["torsion"]
        self.smoothing = lim["friction_smoothing"]
        self.barrier_weight = problem["barrier"]["weight"]
        self.barrier_threshold = problem["barrier"]["threshold"]
        self.barrier_saturation = problem["barrier"].get("saturation")
        self.wc = problem["complementarity_weight"]
        self.contacts = problem["contacts"]
        self.N = len(self.contacts)
        self.x0 = flat_state(problem["initial_state"])
        self.x_ref = [flat_state(s) for s in problem["reference"]["states"]]
        self.u_ref = [flat_input(u) for u in problem["reference"]["inputs"]]
        w = problem["weights"]
        self.w_state = flat_state_weights(w["state"])
        self.w_input = flat_input(w["input"])
        self.w_terminal = flat_state_weights(w["terminal_state"])
        assert len(self.x_ref) == self.N + 1 and len(self.u_ref) == self.N
        assert len(self.w_state) == self.ndx and len(self.w_input) == self.nu

        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        self.f = ca.Function("f", [x, u], [self.transition(x, u)])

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
    def transition(self, x, u):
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

        # Base rotation, n_div sub-steps, R re-evaluated at each.
        tau_sub = tau / n
        qi = q
        for i in range(n):
            delta = tau * (i / n)
            _, cm1, s1, _ = hyperbolic(ls, delta)
            dv = v * cm1 + a0 * s1
            Li = L + (cross(dv, rbar) + etabar * delta) * m
            R = rotation_matrix(qi)
            r_iinv = ca.mtimes(R, ca.DM(self.inertia_inv))
            omega = ca.mtimes(ca.mtimes(r_iinv, R.T), Li) - ca.mtimes(r_iinv, ca.DM(self.lhat))
            qi = qmul(quat_exp(omega * tau_sub), qi)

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
        """½‖diag(w) (x ⊖ x_ref)‖² (cost.rs::state_tracking)."""
        value = 0
        for po, to, n in self.linear_offsets():
            for i in range(n):
                value = value + 0.5 * (w[to + i] * (x[po + i] - x_ref[po + i])) ** 2
        for po, to in self.orientation_offsets():
            q_ref = ca.DM(x_ref[po:po + 4])
            e = quat_log(qmul(x[po:po + 4], qconj(q_ref)))
            for i in range(3):
                value = value + 0.5 * w[to + i] ** 2 * e[i] ** 2
        return value

    def input_tracking(self, u, u_ref, w):
        value = 0
        for i in range(self.nu):
            value = value + 0.5 * (w[i] * (u[i] - u_ref[i])) ** 2
        return value

    def complementarity(self, k, x, u):
        """SPEC section 4 / cost.rs::complementarity (no ½)."""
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

    def constraint_rows(self, k, x, u):
        """The active rows g ≥ 0 of interval k (constraint.rs::evaluate;
        the placeholder rows of an end in the air are left out, they are
        g = 1 and B(1) = 0)."""
        rows = []
        tau = u[U_TAU]
        rows += [tau - self.duration[0], self.duration[1] - tau]
        p = x[P_COM:P_COM + 3]
        R = rotation_matrix(x[P_BASE:P_BASE + 4])
        m = self.mass
        for l, end in enumerate(self.ends):
            pl = x[p_end(l):p_end(l) + 3]
            local = ca.mtimes(R.T, pl - p)
            for i in range(3):
                rows.append(local[i] - end["box_min"][i])
            for i in range(3):
                rows.append(end["box_max"][i] - local[i])
            s = self.contacts[k][l]
            if s is None:
                continue
            iu = u_end(l)
            lam = u[iu + U_LAMBDA]
            rl = u[iu + U_CMP:iu + U_CMP + 3]
            eta_hat = u[iu + U_MOMENT:iu + U_MOMENT + 3]
            rows += [lam, self.stiffness_max - lam]
            gain = m * lam * lam
            frame = ca.DM(self.frames[s])
            f = ca.mtimes(frame.T, (p - pl - rl) * gain)
            eta = ca.mtimes(frame.T, eta_hat * gain)
            radius = ca.sqrt(f[0] ** 2 + f[1] ** 2 + self.smoothing**2)
            rows.append(self.mu * f[2] - radius)
            cx_min, cx_max = end["cop_x"]
            cy_min, cy_max = end["cop_y"]
            rows += [
                eta[0] - cy_min * f[2],
                cy_max * f[2] - eta[0],
                eta[1] + cx_max * f[2],
                -cx_min * f[2] - eta[1],
                eta[2] + self.mu_z * f[2],
                self.mu_z * f[2] - eta[2],
            ]
        return rows

    def barrier(self, g):
        """The relaxed log barrier (barrier.rs), C², smooth for IPOPT; with
        the problem's optional saturation g_s, −log s + (s − 1) − ½(s − 1)²
        (s = g/g_s) below g_s and 0 above, continued quadratically below δ."""
        d = self.barrier_threshold
        gs = self.barrier_saturation
        if gs is None:
            s = (g - 2 * d) / d
            return ca.if_else(g >= d, -ca.log(ca.fmax(g, d)), 0.5 * s * s - 0.5 - math.log(d))
        sd = d / gs
        value_d = -math.log(sd) + (sd - 1) - 0.5 * (sd - 1) ** 2
        slope_d = -((sd - 1) ** 2) / (sd * gs)
        curvature_d = (1 / sd ** 2 - 1) / gs ** 2
        s = ca.fmin(ca.fmax(g, d), gs) / gs
        middle = -ca.log(s) + (s - 1) - 0.5 * (s - 1) ** 2
        h = g - d
        below = value_d + h * (slope_d + 0.5 * h * curvature_d)
        return ca.if_else(g >= gs, 0, ca.if_else(g >= d, middle, below))

    def cost_parts(self, xs, us):
        """(task, limit, complementarity) for states xs[0..N], inputs us[0..N-1]."""
        task, limit, compl = 0, 0, 0
        for k in range(self.N):
            task = task + self.state_tracking(xs[k], self.x_ref[k], self.w_state)
            task = task + self.input_tracking(us[k], self.u_ref[k], self.w_input)
            compl = compl + self.complementarity(k, xs[k], us[k])
            for g in self.constraint_rows(k, xs[k], us[k]):
                limit = limit + self.barrier_weight * self.barrier(g)
        task = task + self.state_tracking(xs[self.N], self.x_ref[self.N], self.w_terminal)
        return task, limit, compl

    # -- numeric helpers -----------------------------------------------------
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
    """Variables w = (u_0, x_1, u_1, x_2, ..., u_{N-1}, x_N); objective J(w);
    equality constraints f(x_k, u_k) − x_{k+1} = 0.

    With interior=True (--interior, not the default) the barrier rows get
    slack variables s (bounds s ≥ 0, equalities g(w) − s = 0) and the
    objective uses B(s) in place of B(g(w)): the same function on the
    feasible set, so the same optimum, but IPOPT's fraction-to-boundary rule
    then keeps the barrier's arguments positive during the iterations.
    """

    def __init__(self, model, interior=False):
        self.model, self.interior = model, interior
        N, nx, nu = model.N, model.nx, model.nu
        self.X = [ca.SX.sym(f"x{k}", nx) for k in range(1, N + 1)]
        self.U = [ca.SX.sym(f"u{k}", nu) for k in range(N)]
        xs = [ca.DM(model.x0)] + self.X
        # Variables interleaved per knot (u_k, x_{k+1}): a banded KKT system.
        self.w = ca.vertcat(*[ca.vertcat(self.U[k], self.X[k]) for k in range(N)])
        task, limit, compl = model.cost_parts(xs, self.U)
        self.objective = task + limit + compl
        self.parts = ca.Function("parts", [self.w], [task, limit, compl])
        self.dynamics = ca.vertcat(*[model.f(xs[k], self.U[k]) - self.X[k] for k in range(N)])
        rows = ca.vertcat(*[ca.vertcat(*model.constraint_rows(k, xs[k], self.U[k])) for k in range(N)])
        self.rows = ca.Function("rows", [self.w], [rows])
        if interior:
            self.s = ca.SX.sym("s", rows.numel())
            barrier = 0
            for i in range(rows.numel()):
                barrier = barrier + model.barrier_weight * model.barrier(self.s[i])
            self.x = ca.vertcat(self.w, self.s)
            self.f = task + compl + barrier
            self.g = ca.vertcat(self.dynamics, rows - self.s)
        else:
            self.x, self.f, self.g = self.w, self.objective, self.dynamics

    def pack(self, states, inputs):
        w = np.concatenate([np.concatenate([inputs[k], states[k + 1]]) for k in range(self.model.N)])
        if self.interior:
            w = np.concatenate([w, np.array(self.rows(w)).ravel()])
        return w

    def unpack(self, x):
        x = np.asarray(x).ravel()
        m = self.model
        step = m.nu + m.nx
        inputs = [x[k * step:k * step + m.nu] for k in range(m.N)]
        states = [m.x0] + [x[k * step + m.nu:(k + 1) * step] for k in range(m.N)]
        return states, inputs

    def w_of(self, x):
        return np.asarray(x).ravel()[: self.w.numel()]

    def bounds(self):
        """Bounds of x and g: s ≥ 0 with --interior, every equality = 0."""
        n_w = self.w.numel()
        n_x, n_g = self.x.numel(), self.g.numel()
        lbx = np.full(n_x, -np.inf)
        lbx[n_w:] = 0.0
        return {"lbx": lbx, "ubx": np.full(n_x, np.inf), "lbg": np.zeros(n_g), "ubg": np.zeros(n_g)}

    def solver(self, hessian, log_file, max_iter, extra=None):
        opts = {
            "ipopt.tol": 1e-8,
            "ipopt.max_iter": max_iter,
            "ipopt.print_level": 5,
            "ipopt.hessian_approximation": hessian,
            "print_time": True,
        }
        if log_file:
            opts["ipopt.output_file"] = log_file
            opts["ipopt.file_print_level"] = 5
            opts["ipopt.print_level"] = 0
        if extra:
            opts.update({"ipopt." + k: v for k, v in extra.items()})
        nlp = {"x": self.x, "f": self.f, "g": self.g}
        return ca.nlpsol("ipopt_sbcd", "ipopt", nlp, opts)


def load_solution(path, model):
    sol = json.load(open(path))
    if sol.get("format") != "sbcd-solution/1":
        sys.exit(f"{path}: not an sbcd-solution/1 file")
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


def compare(model, ours, states, inputs):
    """Largest differences between our solution and IPOPT's."""
    _, s_ours, u_ours = ours
    com = max(np.max(np.abs(a[P_COM:P_COM + 3] - b[P_COM:P_COM + 3])) for a, b in zip(s_ours, states))
    tau = max(abs(a[U_TAU] - b[U_TAU]) for a, b in zip(u_ours, inputs))
    lam = max(
        abs(a[u_end(l) + U_LAMBDA] - b[u_end(l) + U_LAMBDA])
        for a, b in zip(u_ours, inputs)
        for l in range(model.n_ends)
    )
    return com, tau, lam


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("problem")
    ap.add_argument("--solution", help="our solution file (sbcd-solution/1) to check against")
    ap.add_argument("--hessian", choices=["exact", "limited-memory"], default="exact")
    ap.add_argument(
        "--init", default="reference",
        help="reference (our solver's default guess), solution (the --solution file), "
        "or the path of any sbcd-solution/1 file, e.g. an unconverged iterate of "
        "`sbcd solve --max-iter K`")
    ap.add_argument("--log", help="write IPOPT's iteration log here instead of stdout")
    ap.add_argument("--max-iter", type=int, default=3000)
    ap.add_argument(
        "--interior", action="store_true",
        help="not the default: give every barrier row a slack s ≥ 0 (g(w) − s = 0) and "
        "put B(s) in the objective. Same function on the feasible set, same optimum "
        "(the rows are ≥ 0.1 there); IPOPT's fraction-to-boundary rule then keeps the "
        "barrier's arguments positive instead of stepping into the relaxed branch")
    args = ap.parse_args()

    t0 = time.perf_counter()
    model = Model(json.load(open(args.problem)))
    nlp = Nlp(model, args.interior)
    print(f"problem {args.problem}: N = {model.N}, {model.n_ends} ends, "
          f"{nlp.x.numel()} variables, {nlp.g.numel()} equality constraints "
          f"(built in {time.perf_counter() - t0:.1f} s)")

    ours = None
    if args.solution:
        ours = load_solution(args.solution, model)
        sol, s_ours, u_ours = ours
        print(f"\n== model check at our solution ({args.solution}, {sol['status']}, "
              f"{sol['iterations']} iterations)")
        print(f"  max dynamics gap of the CasADi transition at our knots: {model.gaps(s_ours, u_ours):.3e}")
        w_ours = nlp.pack(s_ours, u_ours)
        parts = [float(v) for v in nlp.parts(nlp.w_of(w_ours))]
        total = sum(parts)
        c = sol["cost"]
        rel = abs(total - c["total"]) / max(1.0, abs(c["total"]))
        print(f"  objective at our solution: {total:.12f}   (task {parts[0]:.12f}, "
              f"limit {parts[1]:.12f}, complementarity {parts[2]:.12f})")
        print(f"  our reported cost:         {c['total']:.12f}   (task {c['task']:.12f}, "
              f"limit {c['limit']:.12f}, complementarity {c['complementarity']:.12f})")
        print(f"  relative difference: {rel:.2e}")

    if args.init == "solution":
        if ours is None:
            sys.exit("--init solution needs --solution")
        s_init, u_init = ours[1], ours[2]
    elif args.init != "reference":
        start = load_solution(args.init, model)
        s_init, u_init = start[1], start[2]
        print(f"\n== start: {args.init} ({start[0]['status']}, {start[0]['iterations']} iterations "
              f"of ours, cost {start[0]['cost']['total']:.9f}, max gap {model.gaps(s_init, u_init):.2e})")
    else:
        # reference_guess (problem.rs): reference states, x_0 = initial state.
        s_init = [model.x0] + model.x_ref[1:]
        u_init = model.u_ref
    w_init = nlp.pack(s_init, u_init)

    extra = {}
    if args.init != "reference":
        # IPOPT's least-squares multiplier estimate is discarded above 1000
        # in magnitude by default; the dynamics multipliers here are larger.
        extra["constr_mult_init_max"] = 1e8
    t1 = time.perf_counter()
    solver = nlp.solver(args.hessian, args.log, args.max_iter, extra)
    print(f"\n== IPOPT ({args.hessian} Hessian, from the {args.init} guess"
          f"{', barrier rows as slacks s >= 0' if args.interior else ''}{', ' + str(extra) if extra else ''}); "
          f"solver built in {time.perf_counter() - t1:.1f} s")
    res = solver(x0=w_init, **nlp.bounds())
    stats = solver.stats()
    states, inputs = nlp.unpack(res["x"])
    w_final = nlp.w_of(res["x"])
    parts = [float(v) for v in nlp.parts(w_final)]
    print(f"  status:      {stats['return_status']} (success = {stats['success']})")
    print(f"  iterations:  {stats['iter_count']}")
    print(f"  time:        {stats['t_wall_total']:.3f} s wall in IPOPT "
          f"(callbacks: f {stats.get('t_wall_nlp_f', 0):.3f}, g {stats.get('t_wall_nlp_g', 0):.3f}, "
          f"grad_f {stats.get('t_wall_nlp_grad_f', 0):.3f}, jac_g {stats.get('t_wall_nlp_jac_g', 0):.3f}, "
          f"hess_l {stats.get('t_wall_nlp_hess_l', 0):.3f})")
    print(f"  objective:   {float(res['f']):.12f}, J at IPOPT's states/inputs {sum(parts):.12f}   (task {parts[0]:.9f}, limit {parts[1]:.9f}, "
          f"complementarity {parts[2]:.9f})")
    print(f"  max dynamics gap (tangent, ∞-norm): {model.gaps(states, inputs):.3e}")
    print(f"  smallest |w| of q ⊗ q_ref⁻¹ (0 = a 180° orientation error): {min_abs_w(model, states):.6f}")
    if ours is not None:
        c = ours[0]["cost"]["total"]
        com, tau, lam = compare(model, ours, states, inputs)
        print(f"\n== against our solution")
        print(f"  our cost {c:.12f}, IPOPT's {float(res['f']):.12f}, IPOPT − ours = {float(res['f']) - c:.3e}")
        print(f"  max |Δ CoM| {com:.3e} m, max |Δ τ| {tau:.3e} s, max |Δ λ| {lam:.3e} 1/s")
        print("  durations  ours:  " + " ".join(f"{u[U_TAU]:.4f}" for u in ours[2]))
        print("  durations  IPOPT: " + " ".join(f"{u[U_TAU]:.4f}" for u in inputs))


if __name__ == "__main__":
    main()
