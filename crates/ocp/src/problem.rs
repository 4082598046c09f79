//! The instantiated problem and its [`Problem`] implementation.

use nalgebra::{DMatrix, DVector, Matrix3, Quaternion, UnitQuaternion, Vector3, Vector4};
use sbcd_solver::{
    BoundaryStep, CompactRows, DynamicsPattern, ForwardPass, KnotDerivatives, MirroredRows,
    Problem, Settings, SparsityPattern,
};

use crate::constraint::{self, BoxSample, CompactBoxRows, ConstraintContext};
use crate::contact::Surface;
use crate::cost::{self, CostDerivatives};
use crate::definition::{EndLimits, OcpDefinition, OcpError, Trajectory};
use sbcd_model::layout::{Layout, input};
use sbcd_model::manifold;
use sbcd_model::state::validate_flat_state;
use sbcd_model::transition::{Boundary, BoundaryJacobian, BufferVisitor, Sbcd, TransitionData};

/// Most intervals a problem may have: the solver's workspace holds about
/// 50 kB per knot for two ends, so 10 000 knots take about 0.5 GB.
pub const MAX_INTERVALS: usize = 10_000;

/// Most ends a robot may have: the workspace grows with the square of the
/// tangent size `13 + 6 n_e`.
pub const MAX_ENDS: usize = 16;

/// The iteration cap of [`SbcdProblem::solver_settings`].
pub const SBCD_MAX_ITERATIONS: usize = 3000;

/// The barrier stage at which the rows inside the intervals enter a solve
/// ([`SbcdProblem::solver_settings`]; measured in docs/problem.md, section 5).
pub const INTERIOR_ROWS_LATE_STAGE: usize = 1;

/// Their threshold's factor over the other rows' as they enter.
pub const INTERIOR_ROWS_LATE_SCALE: f64 = 300.0;

/// The exponent `e` of their threshold `S δ (w/w₀)^(e−1)`: the factor
/// shrinks to 38 at the final weight.
pub const INTERIOR_ROWS_LATE_EXPONENT: f64 = 1.15;

/// The superlinear exponent of the barrier's stages with them on (the
/// default 1.5): smaller steps of the weight between the stages at which
/// those rows are still outside (measured with the next two in
/// docs/problem.md, section 5, "The recipe searched").
pub const INTERIOR_ROWS_WEIGHT_EXPONENT: f64 = 1.4;

/// A stage ends at a predicted decrease below this times its weight with
/// them on (the default 10): the stages before the last end sooner.
pub const INTERIOR_ROWS_STAGE_TOLERANCE: f64 = 20.0;

/// The Armijo constant with them on (the default 1e-4): a step must
/// achieve a tenth of its predicted merit decrease.
pub const INTERIOR_ROWS_ARMIJO: f64 = 0.1;

/// The line search's boundary trial with them on, at the last three stages.
pub const INTERIOR_ROWS_BOUNDARY_STEP: BoundaryStep = BoundaryStep {
    fraction: 0.99,
    largest_weight: 1e-4,
};

/// Per-knot scratch of the SBCD problem.
pub struct SbcdKnotData {
    transition: TransitionData,
    /// A tangent vector (the terminal value's state error).
    error: DVector<f64>,
    /// The Jacobians at the box samples' sub-step boundaries.
    boundaries: Vec<BoundaryJacobian>,
}

/// Prefetches the buffers it is handed ([`SbcdProblem`]'s knot-data hint).
struct Prefetch;

impl BufferVisitor for Prefetch {
    fn visit<T>(&mut self, buffer: &[T]) {
        sbcd_solver::prefetch(buffer);
    }
}

/// The SBCD optimal control problem, validated and ready for the solver.
#[derive(Debug, Clone)]
pub struct SbcdProblem {
    definition: OcpDefinition,
    model: Sbcd,
    surface_frames: Vec<Matrix3<f64>>,
    terminal_value: TerminalValue,
    /// Seconds of interval 0 that ran before `x_0` (the phase clock of a
    /// receding horizon, [`SbcdProblem::set_first_interval_elapsed`]).
    first_interval_elapsed: f64,
    /// The running phase's committed input and its weight
    /// ([`SbcdProblem::set_running_input_anchor`]; weight 0: none).
    running_anchor: DVector<f64>,
    running_anchor_weight: f64,
    interior_rows: bool,
    /// The rows' two-sided bounds ([`constraint::RowLayout::mirrored_rows`]).
    mirrored_rows: Vec<MirroredRows>,
    /// The box samples' rows, compact ([`constraint::RowLayout::fill_compact_rows`]).
    compact_rows: CompactRows,
    /// Each column of `G`'s place among the compact rows' columns.
    compact_position: Vec<usize>,
}

/// The shortest remainder of a running phase (s): the lower bound of `τ_0`
/// once the phase could already end ([`SbcdProblem::duration_range`]).
pub const SHORTEST_REMAINDER: f64 = 1e-3;

/// The duration range of an interval of which `elapsed` seconds have run
/// ([`SbcdProblem::duration_range`]).
pub fn duration_range([tau_min, tau_max]: [f64; 2], elapsed: f64) -> [f64; 2] {
    if elapsed > 0.0 {
        [
            (tau_min - elapsed).max(SHORTEST_REMAINDER),
            (tau_max - elapsed).max(2.0 * SHORTEST_REMAINDER),
        ]
    } else {
        [tau_min, tau_max]
    }
}

/// A quadratic terminal cost `gᵀe + ½ eᵀ H e`, `e = x_N ⊖ (x_N^ref ⊕ d)`,
/// that replaces the terminal tracking term while `active`
/// ([`SbcdProblem::set_terminal_value`]). Its buffers are allocated with
/// the problem, so that a receding horizon can set it every replan.
#[derive(Debug, Clone)]
struct TerminalValue {
    active: bool,
    /// `d`, the centre's offset from the terminal reference (tangent).
    offset: DVector<f64>,
    /// `g` (tangent).
    gradient: DVector<f64>,
    /// `H` (symmetric).
    hessian: DMatrix<f64>,
    /// `x_N^ref ⊕ d`, kept up to date with the reference.
    center: DVector<f64>,
}

fn check_finite(field: &str, values: &[f64]) -> Result<(), OcpError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(OcpError::new(
            format!("{field}[{i}]"),
            values[i],
            "must be finite",
        )),
        None => Ok(()),
    }
}

/// Physical bounds on the problem's numbers: far past them the closed form
/// and the costs overflow (a value of 1e308 ends in NaN), well inside them
/// every robot and scene this program is for.
pub mod bounds {
    /// Largest coordinate of a position: a surface's origin or extent, a
    /// CoM or end position of a state (m: 1000 km).
    pub const POSITION: f64 = 1e6;
    /// Largest extent of a kinematic box or a sole's CoP range, and of a
    /// surface's margin (m).
    pub const LOCAL_LENGTH: f64 = 1e3;
    /// Largest entry of a state other than a position, and of an input.
    pub const STATE_ENTRY: f64 = 1e9;
    /// Longest `τ_max` of `limits.duration` (s).
    pub const DURATION: f64 = 1e3;
    /// Largest `limits.stiffness_max` (1/s).
    pub const STIFFNESS: f64 = 1e4;
    /// Largest friction coefficient `μ`, and torsion `μ_z` (m).
    pub const FRICTION: f64 = 1e3;
    /// Largest friction smoothing `ς` (N).
    pub const FRICTION_SMOOTHING: f64 = 1e6;
    /// Largest weight (tracking or complementarity).
    pub const WEIGHT: f64 = 1e12;
}

/// Every value finite and of magnitude at most `bound`; `field[i]` names one that is not.
pub(crate) fn check_within(field: &str, values: &[f64], bound: f64) -> Result<(), OcpError> {
    match values
        .iter()
        .position(|v| !(v.is_finite() && v.abs() <= bound))
    {
        Some(i) => Err(OcpError::new(
            format!("{field}[{i}]"),
            values[i],
            format!("must be finite and within ±{bound:e}"),
        )),
        None => Ok(()),
    }
}

/// `value` finite, positive and at most `bound`.
fn check_positive_below(field: &str, value: f64, bound: f64) -> Result<(), OcpError> {
    if !(value > 0.0 && value <= bound) {
        return Err(OcpError::new(
            field,
            value,
            format!("must be positive and at most {bound:e}"),
        ));
    }
    Ok(())
}

/// A flat state's positions (CoM, ends) within [`bounds::POSITION`], its
/// other entries within [`bounds::STATE_ENTRY`]; `field.com[0]` names one
/// that is not (the state's own fields, as files write them).
pub fn check_state_bounds(field: &str, x: &[f64], layout: &Layout) -> Result<(), OcpError> {
    use sbcd_model::layout::{point, point_field};
    let is_position = |i: usize| {
        (point::COM..point::COM + 3).contains(&i)
            || (0..layout.n_ends).any(|l| {
                let at = layout.point_end(l) + point::END_POSITION;
                (at..at + 3).contains(&i)
            })
    };
    for (i, &v) in x.iter().enumerate() {
        let bound = if is_position(i) {
            bounds::POSITION
        } else {
            bounds::STATE_ENTRY
        };
        if !(v.is_finite() && v.abs() <= bound) {
            return Err(OcpError::new(
                format!("{field}.{}", point_field(i)),
                v,
                format!("must be finite and within ±{bound:e}"),
            ));
        }
    }
    Ok(())
}

/// A flat input's entries within [`bounds::STATE_ENTRY`] and its duration
/// within [`bounds::DURATION`]; `field.ends[0].cmp_offset[1]` names one that is not.
pub fn check_input_bounds(field: &str, u: &[f64]) -> Result<(), OcpError> {
    use sbcd_model::layout::{input, input_field};
    for (i, &v) in u.iter().enumerate() {
        let bound = if i == input::DURATION {
            bounds::DURATION
        } else {
            bounds::STATE_ENTRY
        };
        if !(v.is_finite() && v.abs() <= bound) {
            return Err(OcpError::new(
                format!("{field}.{}", input_field(i)),
                v,
                format!("must be finite and within ±{bound:e}"),
            ));
        }
    }
    Ok(())
}

/// Checks a robot's ends: each its own name, kinematic boxes and CoP
/// ranges ordered and within [`bounds::LOCAL_LENGTH`] (shared by problems
/// and robot files, whose fields have the same names).
pub fn validate_ends(ends: &[EndLimits]) -> Result<(), OcpError> {
    for (l, e) in ends.iter().enumerate() {
        if let Some(first) = ends[..l].iter().position(|o| o.name == e.name) {
            return Err(OcpError::new(
                format!("ends[{l}].name"),
                &e.name,
                format!("is also the name of ends[{first}]: every end needs its own"),
            ));
        }
        check_within(
            &format!("ends[{l}].box_min"),
            e.box_min.as_slice(),
            bounds::LOCAL_LENGTH,
        )?;
        check_within(
            &format!("ends[{l}].box_max"),
            e.box_max.as_slice(),
            bounds::LOCAL_LENGTH,
        )?;
        check_within(&format!("ends[{l}].cop_x"), &e.cop_x, bounds::LOCAL_LENGTH)?;
        check_within(&format!("ends[{l}].cop_y"), &e.cop_y, bounds::LOCAL_LENGTH)?;
        for i in 0..3 {
            check_range(
                &format!("ends[{l}].box[{i}]"),
                [e.box_min[i], e.box_max[i]],
                false,
            )?;
        }
        check_range(&format!("ends[{l}].cop_x"), e.cop_x, false)?;
        check_range(&format!("ends[{l}].cop_y"), e.cop_y, false)?;
    }
    Ok(())
}

fn check_range(field: &str, range: [f64; 2], strictly_positive_min: bool) -> Result<(), OcpError> {
    check_finite(field, &range)?;
    if range[0] > range[1] {
        return Err(OcpError::new(field, range, "min must not exceed max"));
    }
    if strictly_positive_min && range[0] <= 0.0 {
        return Err(OcpError::new(field, range, "min must be positive"));
    }
    Ok(())
}

fn check_weights(field: &str, w: &DVector<f64>, len: usize) -> Result<(), OcpError> {
    if w.len() != len {
        return Err(OcpError::new(
            field,
            w.len(),
            format!("must have {len} entries"),
        ));
    }
    for (i, &v) in w.iter().enumerate() {
        if !(0.0..=bounds::WEIGHT).contains(&v) {
            return Err(OcpError::new(
                format!("{field}[{i}]"),
                v,
                format!("must be in 0 ..= {:e}", bounds::WEIGHT),
            ));
        }
    }
    Ok(())
}

impl SbcdProblem {
    /// Validates a definition and builds the problem.
    pub fn new(definition: OcpDefinition) -> Result<Self, OcpError> {
        let n_ends = definition.ends.len();
        if n_ends == 0 || n_ends > MAX_ENDS {
            return Err(OcpError::new(
                "ends",
                n_ends,
                format!("the robot needs 1 ..= {MAX_ENDS} ends"),
            ));
        }
        if definition.contacts.len() > MAX_INTERVALS {
            return Err(OcpError::new(
                "contacts",
                definition.contacts.len(),
                format!("at most {MAX_INTERVALS} intervals"),
            ));
        }
        let model =
            Sbcd::new(definition.robot, definition.params, n_ends).map_err(OcpError::from)?;
        let layout = model.layout();
        let d = &definition;

        for (i, s) in d.surfaces.iter().enumerate() {
            check_within(
                &format!("surfaces[{i}].origin"),
                s.origin.as_slice(),
                bounds::POSITION,
            )?;
            check_finite(&format!("surfaces[{i}].normal"), s.normal.as_slice())?;
            if (s.normal.norm() - 1.0).abs() > 1e-6 {
                return Err(OcpError::new(
                    format!("surfaces[{i}].normal"),
                    s.normal.as_slice(),
                    "must be a unit vector",
                ));
            }
            if let Some(e) = &s.extent {
                let vertices: Vec<f64> = e.vertices.iter().flat_map(|v| [v.x, v.y]).collect();
                check_within(
                    &format!("surfaces[{i}].extent"),
                    &vertices,
                    bounds::POSITION,
                )?;
                if !e.is_convex_counter_clockwise() {
                    return Err(OcpError::new(
                        format!("surfaces[{i}].extent"),
                        &e.vertices,
                        "must be a convex polygon of at least 3 vertices, counter-clockwise",
                    ));
                }
                if !(0.0..=bounds::LOCAL_LENGTH).contains(&e.margin) {
                    return Err(OcpError::new(
                        format!("surfaces[{i}].margin"),
                        e.margin,
                        format!("must be in 0 ..= {:e}", bounds::LOCAL_LENGTH),
                    ));
                }
            }
        }
        validate_ends(&d.ends)?;
        check_range("limits.duration", d.limits.duration, true)?;
        check_positive_below("limits.duration[1]", d.limits.duration[1], bounds::DURATION)?;
        check_positive_below(
            "limits.stiffness_max",
            d.limits.stiffness_max,
            bounds::STIFFNESS,
        )?;
        check_positive_below("limits.friction", d.limits.friction, bounds::FRICTION)?;
        check_positive_below(
            "limits.friction_smoothing",
            d.limits.friction_smoothing,
            bounds::FRICTION_SMOOTHING,
        )?;
        if !(0.0..=bounds::FRICTION).contains(&d.limits.torsion) {
            return Err(OcpError::new(
                "limits.torsion",
                d.limits.torsion,
                format!("must be in 0 ..= {:e}", bounds::FRICTION),
            ));
        }
        d.barrier.settings().validate().map_err(OcpError::from)?;
        if !(0.0..=bounds::WEIGHT).contains(&d.complementarity_weight) {
            return Err(OcpError::new(
                "complementarity_weight",
                d.complementarity_weight,
                format!("must be in 0 ..= {:e}", bounds::WEIGHT),
            ));
        }

        let horizon = d.contacts.len();
        if horizon == 0 {
            return Err(OcpError::new(
                "contacts",
                0,
                "the horizon needs at least one interval",
            ));
        }
        for (k, row) in d.contacts.rows.iter().enumerate() {
            if row.len() != n_ends {
                return Err(OcpError::new(
                    format!("contacts[{k}]"),
                    row,
                    format!("must have one entry per end ({n_ends})"),
                ));
            }
            for (l, s) in row.iter().enumerate() {
                if let Some(s) = s
                    && *s >= d.surfaces.len()
                {
                    return Err(OcpError::new(
                        format!("contacts[{k}][{l}]"),
                        s,
                        format!("unknown surface (there are {})", d.surfaces.len()),
                    ));
                }
            }
        }
        if d.reference_states.len() != horizon + 1 {
            return Err(OcpError::new(
                "reference.states",
                d.reference_states.len(),
                format!("must hold N + 1 = {} states (N from contacts)", horizon + 1),
            ));
        }
        if d.reference_inputs.len() != horizon {
            return Err(OcpError::new(
                "reference.inputs",
                d.reference_inputs.len(),
                format!("must hold N = {horizon} inputs (N from contacts)"),
            ));
        }
        validate_flat_state(d.initial_state.as_slice(), n_ends)
            .map_err(|e| OcpError::from(e).within("initial_state"))?;
        check_state_bounds("initial_state", d.initial_state.as_slice(), &layout)?;
        for (k, x) in d.reference_states.iter().enumerate() {
            let field = format!("reference.states[{k}]");
            validate_flat_state(x.as_slice(), n_ends)
                .map_err(|e| OcpError::from(e).within(&field))?;
            check_state_bounds(&field, x.as_slice(), &layout)?;
        }
        for (k, u) in d.reference_inputs.iter().enumerate() {
            if u.len() != layout.nu() {
                return Err(OcpError::new(
                    format!("reference.inputs[{k}]"),
                    u.len(),
                    format!("must have {} entries", layout.nu()),
                ));
            }
            check_input_bounds(&format!("reference.inputs[{k}]"), u.as_slice())?;
        }
        check_weights("weights.state", &d.weights.state, layout.ndx())?;
        check_weights("weights.input", &d.weights.input, layout.nu())?;
        check_weights(
            "weights.terminal_state",
            &d.weights.terminal_state,
            layout.ndx(),
        )?;

        let surface_frames = d.surfaces.iter().map(Surface::frame).collect();
        let (nx, ndx) = (layout.nx(), layout.ndx());
        let terminal_value = TerminalValue {
            active: false,
            offset: DVector::zeros(ndx),
            gradient: DVector::zeros(ndx),
            hessian: DMatrix::zeros(ndx, ndx),
            center: DVector::zeros(nx),
        };
        Ok(Self {
            definition,
            model,
            surface_frames,
            terminal_value,
            first_interval_elapsed: 0.0,
            running_anchor: DVector::zeros(layout.nu()),
            running_anchor_weight: 0.0,
            interior_rows: false,
            mirrored_rows: Vec::new(),
            compact_rows: CompactRows::default(),
            compact_position: Vec::new(),
        }
        .with_mirrored_rows())
    }

    /// Commits the running phase to an input (receding horizon only): adds
    /// `½ ρ Σ_{i ≠ τ} w_u,i (u_0,i − ū_i)²` to interval 0's cost, `w_u` the
    /// input weights and `ρ = weight`, so that a replan inside a phase
    /// keeps the force law the phase started with; its duration stays free
    /// (docs/problem.md, section 5, "Phase clock").
    /// `weight` 0 removes it. Allocation-free; fails, changing nothing, on
    /// a wrong size or a non-finite or negative entry.
    pub fn set_running_input_anchor(
        &mut self,
        anchor: &[f64],
        weight: f64,
    ) -> Result<(), OcpError> {
        let nu = self.layout().nu();
        if anchor.len() != nu {
            return Err(OcpError::new(
                "running_input_anchor",
                anchor.len(),
                format!("must have {nu} entries"),
            ));
        }
        check_finite("running_input_anchor", anchor)?;
        if !(weight.is_finite() && weight >= 0.0) {
            return Err(OcpError::new(
                "running_input_anchor.weight",
                weight,
                "must be finite and ≥ 0",
            ));
        }
        self.running_anchor.as_mut_slice().copy_from_slice(anchor);
        self.running_anchor_weight = weight;
        Ok(())
    }

    /// Removes the running phase's input anchor.
    pub fn clear_running_input_anchor(&mut self) {
        self.running_anchor_weight = 0.0;
    }

    /// The running input anchor's cost at `u_0`, its derivatives added when given.
    fn running_anchor_cost(
        &self,
        knot: usize,
        u: &[f64],
        derivatives: Option<(&mut DVector<f64>, &mut DMatrix<f64>)>,
    ) -> f64 {
        let rho = self.running_anchor_weight;
        if knot != 0 || rho == 0.0 {
            return 0.0;
        }
        let w = &self.definition.weights.input;
        let mut value = 0.0;
        // The duration stays free: when to step is the running phase's answer to a disturbance.
        let committed = (0..u.len()).filter(|&i| i != input::DURATION);
        match derivatives {
            Some((g, h)) => {
                for i in committed {
                    let e = u[i] - self.running_anchor[i];
                    value += 0.5 * rho * w[i] * e * e;
                    g[i] += rho * w[i] * e;
                    h[(i, i)] += rho * w[i];
                }
            }
            None => {
                for i in committed {
                    let e = u[i] - self.running_anchor[i];
                    value += 0.5 * rho * w[i] * e * e;
                }
            }
        }
        value
    }

    /// Starts the phase clock: `elapsed` seconds of interval 0 already ran
    /// before `x_0` (a replan inside a phase), so `u_0`'s duration is what is
    /// left of it. Interval 0's duration rows and duration cost then apply to
    /// the whole phase `elapsed + τ_0` (docs/problem.md, section 5, "Phase
    /// clock"). 0, the default, is a window that starts with its interval.
    /// Fails, changing nothing, unless `elapsed` is finite and ≥ 0.
    pub fn set_first_interval_elapsed(&mut self, elapsed: f64) -> Result<(), OcpError> {
        if !(elapsed.is_finite() && elapsed >= 0.0) {
            return Err(OcpError::new(
                "first_interval_elapsed",
                elapsed,
                "must be finite and ≥ 0",
            ));
        }
        self.first_interval_elapsed = elapsed;
        Ok(())
    }

    /// Seconds of interval 0 that ran before `x_0` (0 unless set).
    pub fn first_interval_elapsed(&self) -> f64 {
        self.first_interval_elapsed
    }

    /// The range `[lo, hi]` of interval `interval`'s duration input `τ`:
    /// the limits, except for interval 0 of a running phase (elapsed
    /// `e > 0`), whose remainder has `lo = max(τ_min − e, r)` and
    /// `hi = max(τ_max − e, 2 r)` with `r` = [`SHORTEST_REMAINDER`]: the
    /// phase may end as soon as its whole duration is within the limits,
    /// and one that has run past `τ_max` ends within `2 r`.
    pub fn duration_range(&self, interval: usize) -> [f64; 2] {
        duration_range(
            self.definition.limits.duration,
            if interval == 0 {
                self.first_interval_elapsed
            } else {
                0.0
            },
        )
    }

    /// Replaces the terminal tracking term by the quadratic
    /// `gᵀe + ½ eᵀ H e` with `e = x_N ⊖ (x_N^ref ⊕ offset)` (`offset`,
    /// `gradient`: tangent vectors; `hessian`: `ndx × ndx`, symmetrised
    /// here), e.g. a previous solve's value function (see docs/problem.md,
    /// section 5). The centre follows the terminal reference when the
    /// window shifts or its time is re-anchored. Allocation-free; fails,
    /// changing nothing, on wrong sizes or non-finite entries.
    pub fn set_terminal_value(
        &mut self,
        offset: &[f64],
        gradient: &[f64],
        hessian: &DMatrix<f64>,
    ) -> Result<(), OcpError> {
        let ndx = self.layout().ndx();
        for (field, values, len) in [
            ("terminal_value.offset", offset, ndx),
            ("terminal_value.gradient", gradient, ndx),
            ("terminal_value.hessian", hessian.as_slice(), ndx * ndx),
        ] {
            if values.len() != len {
                return Err(OcpError::new(
                    field,
                    values.len(),
                    format!("must have {len} entries"),
                ));
            }
            check_finite(field, values)?;
        }
        if hessian.nrows() != ndx {
            return Err(OcpError::new(
                "terminal_value.hessian",
                hessian.nrows(),
                format!("must have {ndx} rows"),
            ));
        }
        let t = &mut self.terminal_value;
        t.offset.as_mut_slice().copy_from_slice(offset);
        t.gradient.as_mut_slice().copy_from_slice(gradient);
        for j in 0..ndx {
            for i in 0..ndx {
                t.hessian[(i, j)] = 0.5 * (hessian[(i, j)] + hessian[(j, i)]);
            }
        }
        t.active = true;
        self.update_terminal_center();
        Ok(())
    }

    /// Restores the terminal tracking term of the definition's weights.
    pub fn clear_terminal_value(&mut self) {
        self.terminal_value.active = false;
    }

    /// The centre `x_N^ref ⊕ offset` of the terminal value, while one is set.
    pub fn terminal_value_center(&self) -> Option<&DVector<f64>> {
        self.terminal_value
            .active
            .then_some(&self.terminal_value.center)
    }

    /// Recomputes the terminal value's centre from the terminal reference.
    pub(crate) fn update_terminal_center(&mut self) {
        let layout = self.layout();
        let reference = &self.definition.reference_states[self.horizon()];
        let t = &mut self.terminal_value;
        manifold::integrate(
            &layout,
            reference.as_slice(),
            t.offset.as_slice(),
            t.center.as_mut_slice(),
        );
    }

    /// The terminal cost at `x` (tracking, or the terminal value), with its
    /// derivatives when given; `error` is a tangent scratch.
    fn terminal_cost(
        &self,
        x: &[f64],
        error: &mut [f64],
        derivatives: Option<(&mut DVector<f64>, &mut DMatrix<f64>)>,
    ) -> f64 {
        let d = &self.definition;
        let t = &self.terminal_value;
        if t.active {
            cost::quadratic_value(
                &self.layout(),
                x,
                t.center.as_slice(),
                t.gradient.as_slice(),
                &t.hessian,
                error,
                derivatives,
            )
        } else {
            cost::state_tracking(
                &self.layout(),
                x,
                d.reference_states[self.horizon()].as_slice(),
                d.weights.terminal_state.as_slice(),
                derivatives,
            )
        }
    }

    /// The definition this problem was built from.
    pub fn definition(&self) -> &OcpDefinition {
        &self.definition
    }

    /// Mutable access for the in-place horizon shift of `ocp::shift`, which
    /// keeps the definition valid (sizes, surface indices, finite values).
    pub(crate) fn definition_mut(&mut self) -> &mut OcpDefinition {
        &mut self.definition
    }

    /// The default initial guess: the reference states (with the fixed
    /// initial state first) and inputs. The states need not be consistent
    /// with the dynamics: the solver accepts gaps (multiple shooting).
    pub fn reference_guess(&self) -> Trajectory {
        let d = &self.definition;
        let mut states = d.reference_states.clone();
        states[0] = d.initial_state.clone();
        (states, d.reference_inputs.clone())
    }

    /// Solver settings for this problem: [`SbcdProblem::knot_row_settings`],
    /// and with the rows inside the intervals on, the one-solve recipe
    /// that converges from the reference guess on every shipped task
    /// (docs/problem.md, section 5, "One solve, the rows late"): those rows
    /// enter at barrier stage [`INTERIOR_ROWS_LATE_STAGE`] with their own
    /// threshold ([`INTERIOR_ROWS_LATE_SCALE`], [`INTERIOR_ROWS_LATE_EXPONENT`]),
    /// the barrier's stages are their own ([`INTERIOR_ROWS_WEIGHT_EXPONENT`],
    /// [`INTERIOR_ROWS_STAGE_TOLERANCE`]), the line search is stricter
    /// ([`INTERIOR_ROWS_ARMIJO`]) and takes the boundary trial at the last
    /// stages ([`INTERIOR_ROWS_BOUNDARY_STEP`]).
    pub fn solver_settings(&self) -> Settings {
        let mut settings = self.knot_row_settings();
        if self.interior_rows {
            settings.barrier.late_rows_stage = INTERIOR_ROWS_LATE_STAGE;
            settings.barrier.late_rows_threshold_scale = INTERIOR_ROWS_LATE_SCALE;
            settings.barrier.late_rows_threshold_exponent = INTERIOR_ROWS_LATE_EXPONENT;
            settings.barrier.weight_exponent = INTERIOR_ROWS_WEIGHT_EXPONENT;
            settings.barrier.stage_tolerance = INTERIOR_ROWS_STAGE_TOLERANCE;
            settings.armijo = INTERIOR_ROWS_ARMIJO;
            settings.boundary_step = Some(INTERIOR_ROWS_BOUNDARY_STEP);
        }
        settings
    }

    /// Solver settings for this problem with its rows at interval starts
    /// only: the solver's defaults with the problem's barrier, the
    /// multiple-shooting forward pass and a cap of [`SBCD_MAX_ITERATIONS`]
    /// iterations. A caller with its own route to the rows inside the
    /// intervals starts from these (the planner's two-phase cold solve).
    ///
    /// The closed form is exponentially unstable over an interval (a stance
    /// interval multiplies a CoM error by `cosh(λ̄τ)` ≈ 20 at `τ = 1 s`), so
    /// a nonlinear rollout turns the small model error of a trial step into
    /// a large tracking error downstream; moving states and inputs along the
    /// linearised step and letting gaps open keeps every trial's error local,
    /// and the second-order corrections repair the gaps' curvature error.
    pub fn knot_row_settings(&self) -> Settings {
        Settings {
            barrier: self.definition.barrier.settings(),
            forward_pass: ForwardPass::MultipleShooting,
            max_iterations: SBCD_MAX_ITERATIONS,
            ..Settings::default()
        }
    }

    /// [`SbcdProblem::solver_settings`] on `threads` threads, with an
    /// iteration cap in place of the default one when given.
    pub fn solver_settings_with(&self, max_iterations: Option<usize>, threads: usize) -> Settings {
        let mut settings = Settings {
            threads,
            ..self.solver_settings()
        };
        if let Some(n) = max_iterations {
            settings.max_iterations = n;
        }
        settings
    }

    /// `F_x` `(ndx × ndx)` and `F_u` `(ndx × nu)` of the transition from
    /// `x` under `u` (allocates; for inspection, not for the solver). `None`
    /// when an entry is not finite: a state or input far outside the
    /// model's range overflows the closed form.
    pub fn transition_jacobians(
        &self,
        x: &[f64],
        u: &[f64],
    ) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
        let layout = self.layout();
        let mut data = self.model.create_data();
        let mut next = vec![0.0; layout.nx()];
        let mut fx = DMatrix::zeros(layout.ndx(), layout.ndx());
        let mut fu = DMatrix::zeros(layout.ndx(), layout.nu());
        self.model.step(x, u, &mut data, &mut next);
        self.model.jacobians(x, u, &mut data, &mut fx, &mut fu);
        let finite = fx.iter().chain(fu.iter()).all(|v| v.is_finite());
        finite.then_some((fx, fu))
    }

    /// The transition model.
    pub fn model(&self) -> &Sbcd {
        &self.model
    }

    /// The flat layout.
    pub fn layout(&self) -> Layout {
        self.model.layout()
    }

    /// Contact surfaces' frames (columns: tangent x, tangent y, normal).
    pub fn surface_frames(&self) -> &[Matrix3<f64>] {
        &self.surface_frames
    }

    /// The fixed data of the constraint rows.
    pub fn constraint_context(&self) -> ConstraintContext<'_> {
        ConstraintContext {
            layout: self.layout(),
            mass: self.definition.robot.mass,
            gravity: self.definition.robot.gravity,
            epsilon: self.definition.params.epsilon,
            ends: &self.definition.ends,
            limits: &self.definition.limits,
            contacts: &self.definition.contacts,
            surface_frames: &self.surface_frames,
            surfaces: &self.definition.surfaces,
            extent_rows: self.extent_rows(),
            first_interval_elapsed: self.first_interval_elapsed,
            first_input_committed: self.first_interval_elapsed > 0.0
                && self.running_anchor_weight > 0.0,
            interior: self.interior_rows,
            swing_height: self.definition.params.swing_height,
        }
    }

    /// Seconds of interval `knot` that ran before its knot: the phase
    /// clock's for interval 0, none for the others.
    fn elapsed_before(&self, knot: usize) -> f64 {
        if knot == 0 {
            self.first_interval_elapsed
        } else {
            0.0
        }
    }

    /// Turns the rows inside the intervals on or off (off, the default:
    /// the rows hold at interval starts only; docs/problem.md, section 5).
    /// The number of rows changes with it, so a solver's workspace must be
    /// built after this call.
    pub fn set_interior_rows(&mut self, on: bool) {
        self.interior_rows = on;
        self.fill_row_structure();
    }

    /// The problem with its mirrored and compact rows filled in from its row table.
    fn with_mirrored_rows(mut self) -> Self {
        self.fill_row_structure();
        self
    }

    /// The mirrored and compact rows from the row table, in buffers that
    /// keep their capacity (turning the rows inside the intervals off and
    /// on again allocates nothing).
    fn fill_row_structure(&mut self) {
        let table = self.constraint_context().row_layout();
        table.fill_mirrored_rows(&mut self.mirrored_rows);
        table.fill_compact_rows(&mut self.compact_rows, &mut self.compact_position);
    }

    /// Whether the rows inside the intervals are on.
    pub fn interior_rows(&self) -> bool {
        self.interior_rows
    }

    /// The box samples of the interval from `x` under `u`: the CoM and the
    /// base at their sub-step boundaries ([`constraint::box_sample_boundary`]),
    /// from the transition evaluation `transition` holds (run when it holds
    /// another point), with their Jacobians `jacobians` if given. Only with
    /// the rows inside the intervals on ([`NO_BOX_SAMPLES`] else).
    fn box_samples<'a>(
        &self,
        x: &[f64],
        u: &[f64],
        transition: &mut TransitionData,
        jacobians: Option<&'a [BoundaryJacobian]>,
    ) -> [BoxSample<'a>; constraint::BOX_SAMPLES] {
        debug_assert!(self.interior_rows);
        let n_div = self.definition.params.rotation_substeps;
        let at = |j| constraint::box_sample_boundary(j, n_div);
        let boundaries: [Boundary; constraint::BOX_SAMPLES] =
            self.model.boundaries(x, u, transition, at);
        std::array::from_fn(|j| BoxSample {
            at: boundaries[j],
            jacobian: jacobians.map(|b| &b[j]),
        })
    }

    /// Extent rows per end: the most edges of any surface (0 without extents).
    pub fn extent_rows(&self) -> usize {
        self.definition
            .surfaces
            .iter()
            .map(Surface::edges)
            .max()
            .unwrap_or(0)
    }

    /// Task-tracking cost of knot `knot` (running for `knot < N`, terminal
    /// at `N`: the terminal value when one is set, which this call then
    /// evaluates in a buffer of its own; the solver's calls allocate nothing).
    pub fn task_cost(&self, knot: usize, x: &[f64], u: &[f64]) -> f64 {
        let d = &self.definition;
        let layout = self.layout();
        if knot == self.horizon() {
            let mut error = vec![0.0; layout.ndx()];
            return self.terminal_cost(x, &mut error, None);
        }
        cost::state_tracking(
            &layout,
            x,
            d.reference_states[knot].as_slice(),
            d.weights.state.as_slice(),
            None,
        ) + cost::input_tracking(
            u,
            d.reference_inputs[knot].as_slice(),
            d.weights.input.as_slice(),
            self.elapsed_before(knot),
            None,
        ) + self.running_anchor_cost(knot, u, None)
    }

    /// The complementarity term of this problem over `layout` (its own).
    fn complementarity_term<'a>(&'a self, layout: &'a Layout) -> cost::Complementarity<'a> {
        let d = &self.definition;
        cost::Complementarity {
            layout,
            contacts: &d.contacts,
            surfaces: &d.surfaces,
            weight: d.complementarity_weight,
        }
    }

    /// Complementarity cost of interval `knot < N` (zero at `N`).
    pub fn complementarity_cost(&self, knot: usize, x: &[f64], u: &[f64]) -> f64 {
        if knot == self.horizon() {
            return 0.0;
        }
        cost::complementarity(self.complementarity_term(&self.layout()), knot, x, u, None)
    }
}

/// The box samples with the rows inside the intervals off: placeholders
/// no row reads.
const NO_BOX_SAMPLES: [BoxSample<'static>; constraint::BOX_SAMPLES] =
    [NO_BOX_SAMPLE; constraint::BOX_SAMPLES];
const NO_BOX_SAMPLE: BoxSample<'static> = BoxSample {
    at: Boundary {
        fraction: 0.0,
        com: Vector3::new(0.0, 0.0, 0.0),
        base: UnitQuaternion::new_unchecked(Quaternion::from_vector(Vector4::new(
            0.0, 0.0, 0.0, 1.0,
        ))),
    },
    jacobian: None,
};

impl Problem for SbcdProblem {
    type KnotData = SbcdKnotData;

    fn horizon(&self) -> usize {
        self.definition.contacts.len()
    }
    fn state_size(&self) -> usize {
        self.layout().nx()
    }
    fn tangent_size(&self) -> usize {
        self.layout().ndx()
    }
    fn input_size(&self) -> usize {
        self.layout().nu()
    }
    fn num_constraints(&self, knot: usize) -> usize {
        if knot < self.horizon() {
            self.constraint_context().rows()
        } else {
            0
        }
    }
    fn create_knot_data(&self, _knot: usize) -> SbcdKnotData {
        let layout = self.layout();
        SbcdKnotData {
            transition: self.model.create_data(),
            error: DVector::zeros(layout.ndx()),
            boundaries: vec![BoundaryJacobian::new(layout.n_ends); constraint::BOX_SAMPLES],
        }
    }

    fn prefetch_knot_data(&self, knot: usize, data: &SbcdKnotData) {
        data.transition.visit_value_buffers(&mut Prefetch);
        let d = &self.definition;
        if let (Some(x), Some(u)) = (d.reference_states.get(knot), d.reference_inputs.get(knot)) {
            sbcd_solver::prefetch(x.as_slice());
            sbcd_solver::prefetch(u.as_slice());
        }
    }

    fn integrate(&self, x: &DVector<f64>, dx: &DVector<f64>, out: &mut DVector<f64>) {
        manifold::integrate(
            &self.layout(),
            x.as_slice(),
            dx.as_slice(),
            out.as_mut_slice(),
        );
    }
    fn difference(&self, x0: &DVector<f64>, x1: &DVector<f64>, out: &mut DVector<f64>) {
        manifold::difference(
            &self.layout(),
            x0.as_slice(),
            x1.as_slice(),
            out.as_mut_slice(),
        );
    }

    fn step(
        &self,
        _knot: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        data: &mut SbcdKnotData,
        x_next: &mut DVector<f64>,
    ) {
        self.model.step(
            x.as_slice(),
            u.as_slice(),
            &mut data.transition,
            x_next.as_mut_slice(),
        );
    }

    fn cost(
        &self,
        knot: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        data: &mut SbcdKnotData,
    ) -> f64 {
        if knot == self.horizon() {
            return self.terminal_cost(x.as_slice(), data.error.as_mut_slice(), None);
        }
        self.task_cost(knot, x.as_slice(), u.as_slice())
            + self.complementarity_cost(knot, x.as_slice(), u.as_slice())
    }

    fn constraints(
        &self,
        knot: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        data: &mut SbcdKnotData,
        g: &mut DVector<f64>,
    ) {
        if knot < self.horizon() {
            let (x, u) = (x.as_slice(), u.as_slice());
            let ctx = self.constraint_context();
            if self.interior_rows {
                let samples = self.box_samples(x, u, &mut data.transition, None);
                constraint::evaluate(&ctx, knot, x, u, &samples, g, None, None);
            } else {
                constraint::evaluate(&ctx, knot, x, u, &NO_BOX_SAMPLES, g, None, None);
            }
        }
    }

    fn linearize(
        &self,
        knot: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        data: &mut SbcdKnotData,
        out: &mut KnotDerivatives,
    ) {
        let d = &self.definition;
        let layout = self.layout();
        out.cost_x.as_mut_slice().fill(0.0);
        out.cost_xx.as_mut_slice().fill(0.0);
        if knot == self.horizon() {
            self.terminal_cost(
                x.as_slice(),
                data.error.as_mut_slice(),
                Some((&mut out.cost_x, &mut out.cost_xx)),
            );
            return;
        }
        // The model's pattern, the same at every knot: `out.fx`, `out.fu`
        // are zero outside it (`KnotDerivatives`), so they are not zeroed.
        self.model.jacobians_on_pattern(
            x.as_slice(),
            u.as_slice(),
            &mut data.transition,
            &mut out.fx,
            &mut out.fu,
        );
        out.cost_u.as_mut_slice().fill(0.0);
        out.cost_uu.as_mut_slice().fill(0.0);
        out.cost_ux.as_mut_slice().fill(0.0);
        cost::state_tracking(
            &layout,
            x.as_slice(),
            d.reference_states[knot].as_slice(),
            d.weights.state.as_slice(),
            Some((&mut out.cost_x, &mut out.cost_xx)),
        );
        cost::input_tracking(
            u.as_slice(),
            d.reference_inputs[knot].as_slice(),
            d.weights.input.as_slice(),
            self.elapsed_before(knot),
            Some((&mut out.cost_u, &mut out.cost_uu)),
        );
        self.running_anchor_cost(
            knot,
            u.as_slice(),
            Some((&mut out.cost_u, &mut out.cost_uu)),
        );
        cost::complementarity(
            self.complementarity_term(&layout),
            knot,
            x.as_slice(),
            u.as_slice(),
            Some(CostDerivatives {
                x: &mut out.cost_x,
                u: &mut out.cost_u,
                xx: &mut out.cost_xx,
                uu: &mut out.cost_uu,
            }),
        );
        let sampled;
        let samples: &[BoxSample<'_>] = if self.interior_rows {
            let n_div = d.params.rotation_substeps;
            for (j, out) in data.boundaries.iter_mut().enumerate() {
                let i = constraint::box_sample_boundary(j, n_div);
                self.model.boundary_jacobian(
                    x.as_slice(),
                    u.as_slice(),
                    &mut data.transition,
                    i,
                    out,
                );
            }
            let (x, u) = (x.as_slice(), u.as_slice());
            sampled = self.box_samples(x, u, &mut data.transition, Some(&data.boundaries));
            &sampled
        } else {
            &NO_BOX_SAMPLES
        };
        constraint::evaluate(
            &self.constraint_context(),
            knot,
            x.as_slice(),
            u.as_slice(),
            samples,
            &mut out.constraint,
            Some((&mut out.constraint_x, &mut out.constraint_u)),
            out.compact.is_active().then(|| {
                debug_assert_eq!(out.compact.rows(), self.compact_rows.rows.as_slice());
                CompactBoxRows {
                    jacobian: &mut out.compact,
                    position: &self.compact_position,
                }
            }),
        );
    }

    /// The rows inside the intervals are late: a cold solve may bring them
    /// in after its first barrier stages ([`sbcd_solver::BarrierSettings::late_rows_stage`]).
    fn late_constraint_row(&self, knot: usize, row: usize) -> bool {
        knot < self.horizon() && self.constraint_context().row_layout().is_interior_row(row)
    }

    /// The transition's pattern (`sbcd_model::pattern`): `F_x`, `F_u` are
    /// the model's Jacobians, the same structure at every knot, which
    /// [`Problem::linearize`] writes on the pattern alone: it must be given
    /// `fx`, `fu` zero outside it (as [`KnotDerivatives::zeros`] creates them).
    fn dynamics_pattern(&self, _knot: usize) -> Option<DynamicsPattern> {
        let p = self.model.jacobian_pattern();
        Some(DynamicsPattern {
            fx: SparsityPattern::from_fn(p.fx.nrows(), p.fx.ncols(), |i, j| p.fx[(i, j)]),
            fu: SparsityPattern::from_fn(p.fu.nrows(), p.fu.ncols(), |i, j| p.fu[(i, j)]),
        })
    }

    /// The box samples' lower rows, when the rows inside the intervals are
    /// on; none at knot `N`.
    fn compact_rows(&self, knot: usize) -> Option<&CompactRows> {
        (knot < self.horizon() && self.interior_rows).then_some(&self.compact_rows)
    }

    /// The two-sided bounds among every interval's rows; none at knot `N`.
    fn mirrored_rows(&self, knot: usize) -> &[MirroredRows] {
        if knot < self.horizon() {
            &self.mirrored_rows
        } else {
            &[]
        }
    }

    fn add_constraint_curvature(
        &self,
        knot: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        _data: &mut SbcdKnotData,
        multipliers: &[f64],
        out: &mut KnotDerivatives,
    ) {
        if knot < self.horizon() {
            constraint::add_friction_curvature(
                &self.constraint_context(),
                knot,
                x.as_slice(),
                u.as_slice(),
                multipliers,
                out,
            );
        }
    }
}
